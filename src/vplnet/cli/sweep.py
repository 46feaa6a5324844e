"""``vplnet sweep``: the paper's Fig. 8 parameter sweep (and any other grid), with baselines."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vplnet.cli._common import (
    COLUMN_NAMES,
    DEFAULT_N_JOBS,
    FULL_SET,
    PROG,
    PROTOCOLS,
    QUICK_SET,
    PRESET_NAMES,
    SOLVERS,
    RunError,
    UsageError,
    classifier,
    columns,
    configuration,
    image_set_inputs,
    n_jobs,
    positive,
    refuse_input_overlap,
    seed,
    set_summary,
)
from vplnet._atomic import atomic_path

# option -> default; None in the parser means "not given", so a --config file can fill it
_DEFAULTS = {
    "n_vq": "1-14", "n_pca": "4,6,8,12", "n_llm": "20", "protocol": "loo", "n_splits": 5,
    "every": 4,
    "baselines": True, "n_jobs": DEFAULT_N_JOBS, "scheduler": None, "connect_timeout": 10.0,
    "plot": None, "metric": "scene", "solvers": "exact", "seed": 0, "out": None,
    "preset": "recommended", "features": None, "llm_mode": None, "cell_assignment": None,
}
_PLOT_SUFFIXES = (".png", ".svg", ".pdf")
_METRICS = ("scene", "stability", "gesture", "object")


_MAX_VALUES = 1000  # values of one grid option: a longer sweep would not end
_MAX_CONFIG_BYTES = 2**20  # --config
# Dask's schemes (distributed.comm): the address is checked before a Client is made, since
# a Client that fails to start hangs in its own shutdown and then prints a traceback
_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")


def int_list(text: str) -> list:
    """``"1-14"``, ``"4,6,8,12"`` or ``"1-4,8"`` -> a list of distinct positive ints, in
    the order first given; at most ``_MAX_VALUES`` of them (checked before a range is
    expanded; de-duplicated in linear time)."""
    out = {}  # an ordered set
    for part in str(text).split(","):
        part = part.strip()
        lo, dash, hi = part.partition("-")
        try:
            first = int(lo, 10)
            last = int(hi, 10) if dash else first
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{part!r} is not an integer or a range; write e.g. 1-14 or 4,6,8,12") from None
        if last < first:
            raise argparse.ArgumentTypeError(
                f"range {part!r} is empty (it runs downwards); write e.g. 1-14")
        if first < 1:
            raise argparse.ArgumentTypeError(f"{first} in {text!r} should be a positive "
                                             "integer")
        if last - first + 1 > _MAX_VALUES:
            raise argparse.ArgumentTypeError(
                f"range {part!r} has {last - first + 1} values; expected at most "
                f"{_MAX_VALUES} per option")
        out.update(dict.fromkeys(range(first, last + 1)))
        if len(out) > _MAX_VALUES:
            raise argparse.ArgumentTypeError(
                f"{text[:40]!r}{'...' if len(text) > 40 else ''} has more than "
                f"{_MAX_VALUES} distinct values; expected at most {_MAX_VALUES} per option")
    return list(out)


def scheduler_address(text: str) -> str:
    """``--scheduler``: a Dask address ``SCHEME://HOST[:PORT]`` (tcp, tls, ws, wss, ucx)."""
    scheme, sep, rest = str(text).partition("://")
    if not sep or scheme not in _SCHEMES or not rest or "/" in rest:
        raise UsageError(f"--scheduler {text}: expected an address such as "
                         f"tcp://HOST:PORT (a Dask scheduler; schemes {', '.join(_SCHEMES)})")
    return text


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{value} should be a positive number of seconds")
    return value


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
    p.add_argument("dataset", metavar="DATASET", nargs="?", default=None,
                   help="the image set's folder (labels.csv, or one subfolder per class); "
                        "omit it for the built-in synthetic set")
    p.add_argument("--layout", choices=("csv", "folders"), default="csv",
                   help="csv: DATASET/labels.csv; folders: DATASET/<class>/<image> "
                        "(default: csv)")
    p.add_argument("--columns", type=columns, default=None, metavar="OURS=CSV,...",
                   help="name the CSV's columns, e.g. gesture=class_name,group=subject "
                        f"(ours: {', '.join(COLUMN_NAMES)})")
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
    p.add_argument("--connect-timeout", type=_seconds, default=None, metavar="S",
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
    p.set_defaults(func=run)


_CONVERT = {
    "n_vq": int_list, "n_pca": int_list, "n_llm": int_list, "n_splits": positive,
    "every": positive,
    "n_jobs": n_jobs, "connect_timeout": _seconds, "seed": seed,
}
_CHOICES = {"protocol": PROTOCOLS, "solvers": tuple(SOLVERS), "metric": _METRICS,
            "preset": PRESET_NAMES, "llm_mode": ("wta", "soft"),
            "cell_assignment": ("nearest", "reconstruction", "soft")}


def _read_config(path) -> dict:
    import json

    from vplnet._files import FileRefused, read_bounded

    p = Path(path)
    if not p.is_file():
        raise UsageError(f"--config {path} does not exist or is not a file")
    try:
        raw = read_bounded(p, max_bytes=_MAX_CONFIG_BYTES, expected="a JSON or TOML file")
    except FileRefused as exc:
        raise UsageError(f"--config {path} {exc.reason}") from None
    try:
        if p.suffix.lower() == ".toml":
            import tomllib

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
    out = {}
    for key, value in data.items():
        name = key.replace("-", "_")
        if name not in _DEFAULTS:
            raise UsageError(f"--config {path}: unknown option {key!r}; expected some of "
                             f"{', '.join(sorted(_DEFAULTS))}")
        try:
            if name in ("n_vq", "n_pca", "n_llm") and isinstance(value, list):
                value = int_list(",".join(str(v) for v in value))
            elif name in _CONVERT and value is not None:
                value = _CONVERT[name](str(value))
            elif name == "baselines" and not isinstance(value, bool):
                raise argparse.ArgumentTypeError(f"{value!r} should be true or false")
            elif name in _CHOICES and value not in _CHOICES[name]:
                raise argparse.ArgumentTypeError(
                    f"{value!r} is not one of {', '.join(_CHOICES[name])}")
            elif name in ("scheduler", "plot", "out", "features") and value is not None \
                    and not isinstance(value, str):
                raise argparse.ArgumentTypeError(f"{value!r} should be a string")
        except argparse.ArgumentTypeError as exc:
            raise UsageError(f"--config {path}: {key}: {exc}") from None
        out[name] = value
    return out


def _resolve(args) -> None:
    """Fill the options not given on the command line from --config, then the defaults."""
    config = _read_config(args.config) if args.config else {}
    for name, default in _DEFAULTS.items():
        if getattr(args, name) is None:
            value = config.get(name, default)
            if name in ("n_vq", "n_pca", "n_llm") and isinstance(value, str):
                value = int_list(value)
            setattr(args, name, value)


def _check_out(option, path, suffixes=None) -> None:
    from vplnet.evaluation._sweep import _check_writable

    if suffixes is not None and Path(path).suffix.lower() not in suffixes:
        raise UsageError(f"{option} {path}: expected a file name ending in "
                         f"{', '.join(suffixes)}")
    try:
        _check_writable(path)
    except ValueError as exc:
        raise UsageError(f"{option}: {exc}") from None


def _load(args):
    """(X, targets, groups, poses, name, summary) of the swept set (poses: None for the
    synthetic set, else the pose indices of ImageSet.pose_indices)."""
    from vplnet.cli._common import load_set

    if args.dataset is None:
        from vplnet.data import make_hand_camera_set

        if args.columns is not None or args.layout != "csv":
            raise UsageError("--columns and --layout apply to a DATASET folder, not to the "
                             "synthetic set")
        sizes = QUICK_SET if args.quick else FULL_SET
        data = make_hand_camera_set(**sizes, random_state=args.seed)
        name = f"synthetic set, seed {args.seed}"
        summary = (f"the synthetic set ({sizes['n_gestures']} gestures + "
                   f"{sizes['n_grasps']} grasps, seed {args.seed})")
        return data.X, data.targets, None, None, name, summary
    if args.quick:
        raise UsageError("--quick applies to the synthetic set only (omit DATASET)")
    image_set, _, X = load_set(args)
    for option in ("--out", "--plot"):
        refuse_input_overlap(option, getattr(args, option[2:]), image_set_inputs(image_set))
    name = Path(args.dataset).name or str(args.dataset)
    return X, image_set.targets, image_set.groups, image_set.pose_indices(), name, \
        f"{args.dataset}: {set_summary(image_set)}"


def _window(X):
    """The processing window of the swept windows (the default one, or the synthetic
    set's of the same size)."""
    from vplnet.data import Window

    w = Window()
    if X.shape[1] != w.n_features:
        raise UsageError(f"the swept windows have {X.shape[1]} pixels, not the "
                         f"{w.n_features} of the {w.size[0]} x {w.size[1]} window")
    return w


def _save_plot(result, path, metric) -> None:

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vplnet.plots._sweep import SweepDisplay

    try:
        disp = SweepDisplay.from_results(result, metric=metric)
    except ValueError as exc:
        raise RunError(f"--plot {path}: {exc}") from None
    path = Path(path)
    try:
        with atomic_path(path, suffix=path.suffix) as tmp:
            disp.figure_.savefig(tmp, dpi=120, format=path.suffix.lstrip(".").lower())
    finally:
        plt.close(disp.figure_)


def run(args) -> int:
    _resolve(args)
    if args.synthetic and args.dataset is not None:
        raise UsageError("give DATASET or --synthetic, not both")
    if args.out is None:
        raise UsageError("--out FILE is required (the results file; also resumes an "
                         "interrupted sweep)")
    inputs = [("DATASET", args.dataset), ("--config", args.config)]
    refuse_input_overlap("--out", args.out, inputs)
    refuse_input_overlap("--plot", args.plot, [*inputs, ("--out", args.out)])
    _check_out("--out", args.out)
    if args.plot is not None:
        _check_out("--plot", args.plot, _PLOT_SUFFIXES)
    if args.protocol not in PROTOCOLS:
        raise UsageError(f"--protocol {args.protocol}: expected one of "
                         f"{', '.join(PROTOCOLS)}")
    if args.protocol == "view" and args.every < 2:
        raise UsageError(f"--every {args.every}: the view protocol needs at least 2 (train "
                         "on every K-th pose, test on the rest)")
    if args.protocol in ("stratified", "group") and args.n_splits < 2:
        raise UsageError(f"--n-splits {args.n_splits}: {args.protocol} needs at least 2")
    if args.scheduler is not None:
        scheduler_address(args.scheduler)

    X, Y, groups, poses, name, summary = _load(args)
    if args.protocol == "view" and poses is None:
        raise UsageError("--protocol view: the synthetic set has no poses; use loo, "
                         "stratified or a DATASET")
    if args.protocol == "group" and groups is None:
        if args.dataset is None:
            raise UsageError("--protocol group: the synthetic set has no groups; use loo or "
                             "stratified")
        raise UsageError(f"--protocol group: {args.dataset} has no group column (name it "
                         "with --columns group=<column>)")

    from vplnet.evaluation import sweep

    # the preset and options; the grid sets N_VQ, N_PCA and N_LLM
    base = classifier(argparse.Namespace(**{**vars(args), "n_vq": None, "n_pca": None,
                                            "n_llm": None}), _window(X))

    grid = {"n_vq": args.n_vq, "n_pca": args.n_pca, "n_llm": args.n_llm}
    where = (f"Dask scheduler {args.scheduler}" if args.scheduler
             else f"{args.n_jobs} joblib worker{'s' if args.n_jobs != 1 else ''}")
    folds = {"loo": "", "view": f" (every {args.every}th pose trained)"}.get(
        args.protocol, f" ({args.n_splits} folds)")
    if not args.quiet:
        print(f"{PROG} sweep: {summary}", file=sys.stderr)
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
    except (ValueError, OSError) as exc:
        raise RunError(str(exc)) from None

    print(f"{PROG} sweep: {args.protocol}{folds} on {summary}")
    print(result.format_table(metric=args.metric))
    best = result.best(args.metric)
    if best is not None:
        print(f"* best VPL configuration by {args.metric}: N_VQ={best.n_vq}, "
              f"N_PCA={best.n_pca}, N_LLM={best.n_llm}")
    resumed = len(result.rows) - result.computed
    print(f"{result.computed} configurations computed"
          + (f", {resumed} taken from {args.out}" if resumed else "")
          + f"; wall time {result.wall_seconds:.1f} s on {where}")
    print(f"wrote {args.out}")
    if args.plot is not None:
        _save_plot(result, args.plot, args.metric)
        print(f"wrote {args.plot}")
    return 0


def _spell(values) -> str:
    v = list(values)
    if len(v) > 2 and v == list(range(v[0], v[-1] + 1)):
        return f"{v[0]}-{v[-1]}"
    return ",".join(str(x) for x in v)
