"""``vplnet demo``: leave-one-out on the built-in scenario, next to the paper's table.

The default scenario is the simulated hand camera (``vplnet.sim``, MuJoCo): the paper-sized
set (130 gestures + 60 grasps of 5 parts) is generated once and cached in the user cache
directory by :func:`vplnet.sim.cached_set` (``$VPLNET_CACHE_DIR``, else
``$XDG_CACHE_HOME/vplnet``, else ``~/.cache/vplnet``), in a folder named after the generator
version and the parameters.  ``--scene synthetic``
runs the 2-D procedural set (``make_hand_camera_set``), which needs no MuJoCo.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
import sklearn

from vplnet._presets import make_classifier
from vplnet._version import __version__
from vplnet.cli._common import (
    DEFAULT_N_JOBS,
    FULL_SET,
    PROG,
    QUICK_SET,
    RunError,
    UsageError,
    configuration,
    load_set_or_synthetic,
)
from vplnet.cli._types import n_jobs, seed
from vplnet.cli.sim import progress_printer
from vplnet.data import Window, load_image_set
from vplnet.evaluation import (
    FIG8_GRID,
    PAPER_RESULTS,
    PaperResult,
    cross_validate_predict,
    format_table,
    paper_table,
    sweep,
)
from vplnet.nets import stability_accuracy
from vplnet.plots import SAVE_SUFFIXES, SweepDisplay
from vplnet.sim import SimUnavailable, cached_set, default_cache_dir

# the frames the simulated set is rendered at; Window() cuts them to 81 x 59
SIM_FRAME_SIZE = (162, 118)


def add(subparsers) -> None:
    p = subparsers.add_parser(
        "demo",
        help="leave-one-out on the simulated hand camera, next to the paper's table",
        description=(
            "Generate (once; cached) the simulated hand-camera scenario (MuJoCo: 130 "
            "gesture images and 60 grasps of 5 parts, labelled stable / semi-stable / "
            "unstable as the paper does, by how the fingers sit on the part when the "
            "picture is taken), run leave-one-out on its 81 x 59 windows for the paper's "
            "VPL classifier (raw windows, N_VQ=12, N_PCA=8, N_LLM=20) and plain PCA "
            "(N_VQ=1), and for the recommended configuration (HOG features; see vplnet "
            "train --help) and its N_VQ=1, and print the recognition rates next to "
            "Heidemann & Ritter (2003): "
            "VPL 91 % / 84 %, plain PCA 86 % / 78 % (gesture + object / stability).  "
            "Beside it, the stability of each classifier retrained and scored on the "
            "grasps' physical outcome (lifting and shaking)."),
    )
    p.add_argument("--scene", choices=("sim", "synthetic"), default="sim",
                   help="sim: the simulated hand camera (needs the extra: pip install "
                        "\"vplnet[sim]\"); synthetic: the 2-D procedural set made with "
                        "numpy (default: sim)")
    p.add_argument("--regenerate", action="store_true",
                   help="generate the simulated set again even if it is in the cache")
    p.add_argument("--plot", metavar="FILE", default=None,
                   help="also run the Fig. 8 sweep (N_VQ 1..14 x N_PCA 4, 6, 8, 12; "
                        "stratified 5-fold, not leave-one-out, to keep it to minutes) and "
                        "write its plot to FILE (.png, .pdf, .svg; needs matplotlib)")
    p.add_argument("--seed", type=seed, default=0, metavar="N",
                   help="seed of the set (simulated or synthetic) and of the classifiers "
                        "(default: 0)")
    p.add_argument("--n-jobs", type=n_jobs, default=DEFAULT_N_JOBS, metavar="N",
                   help=("leave-one-out folds fitted in parallel (one BLAS thread each); -1 "
                         "uses all cores; the rates do not depend on it "
                         f"(default: {DEFAULT_N_JOBS})"))
    p.add_argument("--quick", action="store_true",
                   help=(f"a small set ({QUICK_SET['n_gestures']} gestures, "
                         f"{QUICK_SET['n_grasps']} grasps) for a fast check; its rates "
                         "are not comparable with the paper's"))
    p.set_defaults(func=run)


def _sim_set(sizes, seed, regenerate, n_jobs):
    """The simulated set from the cache (:func:`vplnet.sim.cached_set`), generated first if
    missing; (set, X, note, outcome): ``outcome`` is the target table with the physical
    outcome as the stability."""
    where = {}

    def announce(folder):
        where["folder"] = folder
        print(f"{PROG} demo: generating the simulated set into {folder} (once; it is "
              "cached) ...", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    try:
        cached = cached_set(sizes["n_gestures"], sizes["n_grasps"], seed=seed,
                            size=SIM_FRAME_SIZE, regenerate=regenerate, n_jobs=n_jobs,
                            progress=progress_printer("demo"), on_generate=announce)
    except SimUnavailable as exc:
        raise RunError(f"{exc} (or run the demo with --scene synthetic)") from None
    except OSError as exc:
        folder = where.get("folder", default_cache_dir())
        raise RunError(f"cannot write the cache folder {folder} ({exc}); set "
                       "VPLNET_CACHE_DIR to a writable folder") from None
    folder = cached.folder
    if cached.generated:
        note = (f"generated in {time.perf_counter() - t0:.1f} s "
                f"({cached.meta['frames_per_second']:.1f} frames/s), cached in {folder}")
    else:
        note = f"read from the cache {folder}"
    try:
        image_set = load_image_set(folder)
        X = image_set.windows(Window())
        outcome = load_image_set(folder, columns={"stability": "outcome"},
                                 verify=False).targets
    except ValueError as exc:
        raise RunError(f"{exc} (the cache may be damaged: run again with --regenerate)"
                       ) from None
    return image_set, X, note, outcome


def run(args) -> int:
    sizes = QUICK_SET if args.quick else FULL_SET
    if args.plot is not None:
        _check_plot_path(args.plot)
    t0 = time.perf_counter()
    if args.scene == "sim":
        # one generating process: on two cores a second worker's start-up (its own Python
        # and OpenGL context) costs more than it saves on 190 images
        image_set, X, note, outcome = _sim_set(sizes, args.seed, args.regenerate, 1)
        targets = image_set.targets
        n, (height, width) = len(image_set), (59, 81)
        scene_name = "the simulated hand camera (MuJoCo)"
        data_line = (f"  data: vplnet.sim generate_set(n_gestures={sizes['n_gestures']}, "
                     f"n_grasps={sizes['n_grasps']}, seed={args.seed}), 162 x 118 frames "
                     f"-> Window() 81 x 59; {note}")
    else:
        data = load_set_or_synthetic(args).data
        X, targets, outcome = data.X, data.targets, None
        n, (height, width) = len(data), data.images.shape[1:]
        scene_name = "the built-in synthetic hand-camera set"
        data_line = (f"  data: make_hand_camera_set(n_gestures={sizes['n_gestures']}, "
                     f"n_grasps={sizes['n_grasps']}, random_state={args.seed}), made in "
                     f"{time.perf_counter() - t0:.2f} s")

    def progress(label, n_fits):
        print(f"{PROG} demo: leave-one-out for {label} ({n_fits} fits) ...",
              file=sys.stderr, flush=True)

    # the table's rows: the paper's two, then the recommended configuration and its
    # N_VQ = 1; the simulated set's physical outcome retrains each of them on it
    estimators = demo_estimators(args.seed)
    rows = paper_table(X, targets, estimators=estimators, n_jobs=args.n_jobs,
                       callback=progress)
    outcome_rows = None
    if outcome is not None:
        outcome_rows = [
            _stability_loo(est, X, outcome, args.n_jobs,
                           lambda n_fits, r=r: progress(f"{r.label} on the outcome", n_fits))
            for (_, est), r in zip(estimators, rows)]
    plot_line = None
    if args.plot is not None:
        plot_line = _fig8(X, targets, args.plot, args.n_jobs, args.seed)
    wall = time.perf_counter() - t0

    counts = {}
    for s in targets[:, 2]:
        if s:
            counts[s] = counts.get(s, 0) + 1
    stab = ", ".join(f"{counts.get(k, 0)} {k}" for k in ("stable", "semi-stable", "unstable"))
    if outcome is not None:
        out_counts = {k: int((outcome[:, 2] == k).sum()) for k in ("stable", "semi-stable",
                                                                   "unstable")}
        stab += "; outcome " + ", ".join(f"{v} {k}" for k, v in out_counts.items())
    print(f"vplnet {__version__} demo: leave-one-out on {scene_name}"
          f"{' (--quick)' if args.quick else ''}")
    print(f"{n} windows of {width} x {height} pixels: {sizes['n_gestures']} gestures "
          f"(6 classes), {sizes['n_grasps']} grasps (5 objects; {stab}); seed {args.seed}")
    print()
    print(format_table(rows))
    print()
    if outcome_rows is not None:
        print("stability on the physical outcome instead (lifted and shaken: the set's "
              "outcome column), each classifier retrained on it:")
        for r, o in zip(rows, outcome_rows):
            print(f"  {r.label}: {100 * o:.1f} % on the outcome, "
                  f"{100 * r.stability:.1f} % on the paper's label")
        print()
    print("gesture+object: windows whose gesture or object is recognised; stability: on the "
          "object windows recognised as an object"
          + (" (the paper's label: how the fingers sit on the part in the picture);"
             if outcome is not None else ";"))
    print("gestures, objects: windows of each domain recognised (the paper: errors mostly on "
          "gestures).")
    print("paper: Heidemann & Ritter (2003), leave-one-out on 130 gesture and 60 object "
          "camera images; ours are simulated" if args.scene == "sim" else
          "paper: Heidemann & Ritter (2003), leave-one-out on 130 gesture and 60 object "
          "camera images; ours are synthetic", end="")
    print(", so compare the pattern, not the decimals.")
    if args.quick:
        print(f"note: --quick uses {n} windows; run without --quick for the paper's 190.")
    print()
    print("configuration:")
    for (_, est), r in zip(estimators, rows):
        print(f"  {r.label}: {configuration(est)}")
    print(data_line)
    if plot_line:
        print(plot_line)
    print(f"  protocol: leave-one-out (sklearn LeaveOneOut, joblib), n_jobs={args.n_jobs}, "
          f"one BLAS thread per fold ({os.cpu_count()} CPUs)")
    print(f"  versions: vplnet {__version__}, numpy {np.__version__}, scikit-learn "
          f"{sklearn.__version__}, Python {sys.version.split()[0]}")
    print(f"wall time: {wall:.1f} s")
    return 0


def demo_estimators(seed):
    """The demo's rows: ``[(PaperResult, HandCameraClassifier)]`` -- the paper's VPL and
    plain PCA (raw windows), then the recommended configuration and its N_VQ = 1, each
    beside the paper's figures for VPL and for plain PCA."""
    vpl, plain = PAPER_RESULTS
    rec = make_classifier("recommended", random_state=seed)
    rec1 = make_classifier("recommended", n_vq=1, random_state=seed)
    p = {k: rec.get_params()[k] for k in ("n_vq", "n_pca", "n_llm")}
    return [
        (vpl, make_classifier("paper", random_state=seed)),
        (plain, make_classifier("paper", n_vq=1, random_state=seed)),
        (PaperResult("VPL, recommended", p, vpl.scene, vpl.stability), rec),
        (PaperResult("plain PCA, recommended", {**p, "n_vq": 1}, plain.scene,
                     plain.stability), rec1),
    ]


def _stability_loo(estimator, X, Y, n_jobs, progress):
    """Leave-one-out stability rate, the folds of the object windows only.

    The stability rate counts the object windows alone, and each is predicted by the model
    fitted on all the other windows, so leaving out only the object windows gives exactly
    the rate of the full leave-one-out, in a third of the fits.
    """
    rows = np.flatnonzero(Y[:, 1] != "")
    progress(len(rows))
    pred = cross_validate_predict(estimator, X, Y, protocol="loo", test_rows=rows,
                                  n_jobs=n_jobs)
    return stability_accuracy(Y[rows], pred)


def _check_plot_path(path):
    p = Path(path)
    if p.suffix.lower() not in SAVE_SUFFIXES:
        raise UsageError(f"--plot {path}: give a .png, .pdf or .svg file")
    if not p.resolve().parent.is_dir():
        raise UsageError(f"--plot {path}: the folder {p.resolve().parent} does not exist")


def _fig8(X, targets, path, n_jobs, seed):
    """Run the Fig. 8 grid (stratified 5-fold) and save its plot; returns a summary line."""
    print(f"{PROG} demo: Fig. 8 sweep (N_VQ 1..14 x N_PCA 4, 6, 8, 12, stratified 5-fold) "
          "...", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    result = sweep(X, targets, grid=FIG8_GRID, protocol="stratified", n_splits=5,
                   n_jobs=n_jobs, random_state=seed)
    try:
        disp = SweepDisplay.from_results(result)
    except ImportError as exc:
        raise RunError(f"--plot needs matplotlib: pip install \"vplnet[plot]\" ({exc})"
                       ) from None
    target = disp.save(path, dpi=120, tight=True)
    return (f"  Fig. 8: {target} (stratified 5-fold sweep, "
            f"{time.perf_counter() - t0:.1f} s)")
