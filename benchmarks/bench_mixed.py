"""The paper-like mixed domain: VPL against its baselines, leave-one-out and grouped folds.

The domain of ../shared/data/README.md: 6 LSA16 handshapes (the classes numbered 1-6: five,
four, horns, curve, fingers_together, double) x 50 images as the gestures, and 5 COIL-100
objects (2, 7, 12, 17, 22) x 12 poses 30 degrees apart as the objects in the grip -- 360
windows of 81 x 59 (letterbox), no stability labels (no public set has them).

Protocols:
- ``loo``: leave-one-out, the paper's protocol;
- ``group``: 5-fold GroupKFold with the gestures grouped by LSA16 subject (10 signers) and
  the objects by quarter of the turntable (4 groups of 3 poses), so every test window is
  of a person, or a range of views, that the model never saw.

Rows: VPL (12, 8, 20) with the default solvers; the paper-faithful solvers (Sanger's rule,
online LLM); VPL with N_VQ = 1 (plain PCA, the paper's baseline); the improvements on
offer (soft LLM, more components); and the scikit-learn baselines (eigenspace 1-NN,
raw-pixel 1-NN, PCA + RBF-SVM).  Each is cross-validated with the same folds.

    python benchmarks/bench_mixed.py [--protocol loo group] [--n-jobs 2] [--only NAME ...]
    python benchmarks/bench_mixed.py --improvements
"""

from __future__ import annotations

import argparse
import os
import sys
import time


import _benchlib as bl
from vplnet import HandCameraClassifier
from vplnet.data import Window
from vplnet.evaluation import baselines, cross_validate_predict, task_report

def mixed_set():
    """The ImageSet of the domain (12 poses per object), with groups."""
    return bl.mixed_domain(object_pose_step=30)


def estimators(seed):
    vpl = dict(n_vq=12, n_pca=8, n_llm=20, random_state=seed)
    rows = {
        "VPL (12, 8, 20)": HandCameraClassifier(**vpl),
        "VPL (12, 8, 20), paper solvers": HandCameraClassifier(
            **vpl, pca_solver="gha", llm_solver="online"),
        "VPL (12, 8, 20), soft LLM": HandCameraClassifier(**vpl, llm_mode="soft"),
        "VPL (12, 16, 20)": HandCameraClassifier(**{**vpl, "n_pca": 16}),
        "VPL (6, 16, 20)": HandCameraClassifier(**{**vpl, "n_vq": 6, "n_pca": 16}),
        "VPL (12, 8, 20), train shifts 2": HandCameraClassifier(**vpl, train_shifts=2),
    }
    rows.update(baselines(seed))
    return rows


# the improvements beyond the paper, one at a time and together (--improvements)
IMPROVEMENTS = [
    ("VPL (12, 8, 20), raw windows", None, {}),
    ("VPL (12, 8, 20), z-scored windows", "zscore", {}),
    ("VPL (6, 16, 20), z-scored", "zscore", {"n_vq": 6, "n_pca": 16}),
    ("VPL (6, 16, 20), z-scored, soft LLM", "zscore", {"n_vq": 6, "n_pca": 16,
                                                       "llm_mode": "soft"}),
    ("VPL (6, 16, 20), z-scored, soft LLM, train_shifts=2", "zscore",
     {"n_vq": 6, "n_pca": 16, "llm_mode": "soft", "train_shifts": 2}),
    ("VPL (12, 8, 20), cells by reconstruction", None, {"cell_assignment": "reconstruction"}),
    ("VPL (6, 16, 20), z-scored, soft LLM, train_shifts=2, cells by reconstruction",
     "zscore", {"n_vq": 6, "n_pca": 16, "llm_mode": "soft", "train_shifts": 2,
                "cell_assignment": "reconstruction"}),
]


def improvements(s, seed, n_jobs):
    rows = []
    windows = {None: s.windows(Window()), "zscore": s.windows(Window(normalize="zscore"))}
    named = [(n, norm, HandCameraClassifier(**{"n_vq": 12, "n_pca": 8, "n_llm": 20,
                                               "random_state": seed, **kw}))
             for n, norm, kw in IMPROVEMENTS]
    for norm in (None, "zscore"):
        tag = "z-scored" if norm else "raw windows"
        named += [(f"{n}, {tag}", norm, est) for n, est in baselines(seed).items()
                  if "1-NN" in n]
    for name, norm, est in named:
        rates = []
        for protocol in ("group", "stratified"):
            Y = cross_validate_predict(est, windows[norm], s.targets, protocol=protocol,
                                       n_splits=5, groups=s.groups, random_state=seed,
                                       n_jobs=n_jobs)
            rates.append(f"{100 * task_report(s.targets, Y).scene:.1f} %")
        print(f"  {name}: {rates}", file=sys.stderr, flush=True)
        rows.append([name, *rates])
    print("\nimprovements beyond the paper (5-fold grouped / 5-fold stratified)")
    bl.table(["configuration", "grouped", "stratified"], rows)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--protocol", nargs="+", default=["loo", "group"],
                   choices=("loo", "group", "stratified"))
    p.add_argument("--n-jobs", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--only", nargs="+", default=None, help="rows whose name starts so")
    p.add_argument("--improvements", action="store_true",
                   help="instead: the options beyond the paper, grouped and stratified")
    args = p.parse_args(argv)
    s = mixed_set()
    if args.improvements:
        improvements(s, args.seed, args.n_jobs)
        return
    X = s.windows(Window())
    counts = s.class_counts()
    print(f"mixed domain: {len(s)} windows of 81 x 59: "
          f"{sum(counts['gesture'].values())} gestures ({len(counts['gesture'])} LSA16 "
          f"handshapes), {sum(counts['object'].values())} objects ({len(counts['object'])} "
          f"COIL-100 objects x 12 poses); {bl.cpu_model()}, {os.cpu_count()} CPUs, "
          f"n_jobs={args.n_jobs}, seed {args.seed}")
    for protocol in args.protocol:
        rows = []
        for name, est in estimators(args.seed).items():
            if args.only and not any(name.startswith(o) for o in args.only):
                continue
            t0 = time.perf_counter()
            Y = cross_validate_predict(est, X, s.targets, protocol=protocol, n_splits=5,
                                       groups=s.groups, random_state=args.seed,
                                       n_jobs=args.n_jobs)
            seconds = time.perf_counter() - t0
            r = task_report(s.targets, Y)
            rows.append([name, f"{100 * r.scene:.1f} %", f"{100 * r.gesture:.1f} %",
                         f"{100 * r.object:.1f} %", f"{r.gesture_errors} / {r.object_errors}"
                         f" / {r.cross_domain_errors}", f"{seconds:.0f} s"])
            print(f"  {protocol}: {name}: {100 * r.scene:.1f} % ({seconds:.0f} s)",
                  file=sys.stderr, flush=True)
        title = {"loo": f"leave-one-out ({len(s)} folds)",
                 "group": "5-fold GroupKFold (subjects / turntable quarters)",
                 "stratified": "5-fold stratified"}[protocol]
        print(f"\n{title}")
        bl.table(["model", "gesture+object", "gestures", "objects",
                  "errors: gesture / object / across", "wall"], rows)


if __name__ == "__main__":
    main()
