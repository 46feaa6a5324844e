"""``vplnet demo``: leave-one-out on the built-in set, next to the paper's table."""

from __future__ import annotations

import os
import sys
import time

from vplnet.cli._common import (
    DEFAULT_N_JOBS,
    FULL_SET,
    PROG,
    QUICK_SET,
    n_jobs,
    seed,
)


def add(subparsers) -> None:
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
    p.add_argument("--seed", type=seed, default=0, metavar="N",
                   help="seed of the synthetic set and of the classifiers (default: 0)")
    p.add_argument("--n-jobs", type=n_jobs, default=DEFAULT_N_JOBS, metavar="N",
                   help=("leave-one-out folds fitted in parallel (one BLAS thread each); -1 "
                         "uses all cores; the rates do not depend on it "
                         f"(default: {DEFAULT_N_JOBS})"))
    p.add_argument("--quick", action="store_true",
                   help=(f"a small set ({QUICK_SET['n_gestures']} gestures, "
                         f"{QUICK_SET['n_grasps']} grasps) for a fast check; its rates "
                         "are not comparable with the paper's"))
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy as np
    import sklearn

    from vplnet._version import __version__
    from vplnet.data import make_hand_camera_set
    from vplnet.evaluation import format_table, paper_table

    sizes = QUICK_SET if args.quick else FULL_SET
    t0 = time.perf_counter()
    data = make_hand_camera_set(**sizes, random_state=args.seed)
    t_data = time.perf_counter() - t0
    n, (height, width) = len(data), data.images.shape[1:]

    def progress(label, n_fits):
        print(f"{PROG} demo: leave-one-out for {label} ({n_fits} fits) ...",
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
