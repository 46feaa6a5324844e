"""The descriptor study: which configuration to recommend, on every test bed, against fair
baselines (the same features, the same folds).

Test beds (the protocol of each in brackets):

- ``sim``: the simulated demo set of ``vplnet demo`` (130 gestures + 60 grasps, seed 0;
  generated once into the user cache) [leave-one-out];
- ``synthetic``: the 2-D procedural set (``make_hand_camera_set(130, 60)``) [leave-one-out];
- ``mixed``: the paper-like mixed domain of ../shared/data (6 LSA16 handshapes x 50 + 5
  COIL-100 objects x 12 poses) [leave-one-out];
- ``mixed-group``: the same, 5 folds grouped by signer / quarter of the turntable;
- ``coil20``: COIL-20 resized to 81 x 59, trained on every 4th pose, tested on the 1,080
  between [view].

Rows on every bed: the paper's VPL (raw windows, 12/8/20), the recommended configuration
(``vplnet.PRESETS["recommended"]``) and the same with N_VQ = 1 (local above global?), and
the baselines of :func:`vplnet.evaluation.baselines` twice: on the raw windows and on the
recommended descriptor's features.  The summary prints, per bed, the recommended VPL
against the best baseline of each kind.

    python benchmarks/bench_descriptors.py [--beds sim,synthetic,mixed,mixed-group,coil20]
                                           [--n-jobs 2] [--seed 0] [--quick]

``--quick`` uses 10-fold stratified instead of leave-one-out (a smoke run; its figures are not
the goals').  ``--tune`` instead runs the nested cross-validation of ``vplnet evaluate
--tune`` (``nested_cross_validate`` over ``TUNE_GRID``) on each bed -- 10 stratified outer
folds where the bed's protocol is leave-one-out -- and prints the outer rates and the
configurations the inner searches chose.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

import _benchlib as bl
from vplnet import PRESETS, make_classifier
from vplnet.evaluation import ResultRow, baselines, cross_validate_predict, format_table
from vplnet.features import describe_descriptor

BEDS = ("sim", "synthetic", "mixed", "mixed-group", "coil20")


def load_bed(name, seed):
    """``(X, Y, protocol kwargs)`` of a test bed."""
    if name == "sim":
        os.environ.setdefault("VPLNET_CACHE_DIR", os.path.expanduser("~/.cache/vplnet"))
        from vplnet.data import Window, load_image_set
        from vplnet.sim import cached_set

        image_set = load_image_set(cached_set(130, 60, seed=seed).folder)
        return image_set.windows(Window()), image_set.targets, {"protocol": "loo"}
    if name == "synthetic":
        from vplnet.data import make_hand_camera_set

        d = make_hand_camera_set(130, 60, random_state=seed)
        return d.X.astype(np.float32), d.targets, {"protocol": "loo"}
    if name in ("mixed", "mixed-group"):
        from vplnet.data import Window

        s = bl.mixed_domain(object_pose_step=30)
        X = s.windows(Window())
        if name == "mixed":
            return X, s.targets, {"protocol": "loo"}
        return X, s.targets, {"protocol": "group", "n_splits": 5, "groups": s.groups}
    if name == "coil20":
        X, obj, pose = bl.load_coil20_windows()
        Y = np.full((len(X), 3), "", dtype=object)
        Y[:, 1] = [str(o) for o in obj]
        return X, Y, {"protocol": "view", "poses": pose, "every": 4}
    raise SystemExit(f"unknown bed {name!r}; expected some of {', '.join(BEDS)}")


def rows_of(seed):
    """``[(label, kind, estimator)]``: kind is "vpl", "raw" or "features"."""
    rec = make_classifier("recommended", random_state=seed)
    out = [("VPL, the paper's (raw, 12/8/20)", "vpl", make_classifier("paper",
                                                                       random_state=seed)),
           ("VPL, recommended", "vpl", rec),
           ("VPL, recommended with N_VQ=1", "vpl", make_classifier("recommended", n_vq=1,
                                                                   random_state=seed))]
    for kind, d in (("raw", None), ("features", rec.descriptor)):
        for label, est in baselines(seed, descriptor=d).items():
            if label.startswith("plain PCA"):
                continue
            tag = "raw" if d is None else describe_descriptor(d)
            out.append((f"{label} [{tag}]", kind, est))
    return out


def run_bed(name, args):
    X, Y, cv = load_bed(name, args.seed)
    if args.quick and cv["protocol"] == "loo":
        cv = {"protocol": "stratified", "n_splits": 10, "random_state": args.seed}
    n = len(X)
    print(f"## {name}: {n} windows, protocol {cv['protocol']}"
          + (f" ({cv.get('n_splits')} folds)" if cv["protocol"] in ("group", "stratified")
             else "") + "\n", flush=True)
    results = []
    for label, kind, est in rows_of(args.seed):
        t = time.perf_counter()
        out = cross_validate_predict(est, X, Y, n_jobs=args.n_jobs, **cv)
        Yt, pred = (Y, out) if cv["protocol"] != "view" else (Y[out[1]], out[0])
        row = ResultRow.from_predictions(label, Yt, pred, seconds=time.perf_counter() - t)
        results.append((kind, row))
        print(f"  {label}: {100 * row.scene:.1f} %", file=sys.stderr, flush=True)
    print(format_table([r for _, r in results]))
    print()
    return results


def tune_bed(name, args):
    from vplnet.evaluation import TUNE_GRID, nested_cross_validate, task_report, tune_grid

    X, Y, cv = load_bed(name, args.seed)
    if cv["protocol"] == "loo":
        cv = {"protocol": "stratified", "n_splits": 10}
    kw = {k: v for k, v in cv.items() if k != "random_state"}
    print(f"## {name}: nested cross-validation, outer {cv['protocol']}"
          + (f" ({cv['n_splits']} folds)" if "n_splits" in cv else "")
          + f", inner 3-fold, {len(tune_grid())} configurations per fold\n", flush=True)
    res = nested_cross_validate(make_classifier("recommended", random_state=args.seed), X, Y,
                                grid=TUNE_GRID, random_state=args.seed, n_jobs=args.n_jobs,
                                callback=lambda k, n, c: print(f"  fold {k}/{n}", file=sys.stderr,
                                                               flush=True), **kw)
    r = task_report(Y[res.test_index], res.Y_pred)
    print(f"outer (honest) gesture + object {100 * r.scene:.1f} %"
          + ("" if r.stability != r.stability else f", stability {100 * r.stability:.1f} %")
          + f"; {res.seconds:.0f} s")
    for text, count in res.choices():
        print(f"  {count} x {text}")
    print()


def summary(all_results):
    head = ("bed", "VPL recommended", "its N_VQ=1", "paper's VPL", "best raw baseline",
            "best baseline on the same features")
    body = []
    for bed, res in all_results.items():
        by = {r.label: r for _, r in res}

        def best(kind):
            r = max((r for k, r in res if k == kind), key=lambda r: r.scene)
            return f"{100 * r.scene:.1f} % ({r.label.rsplit(' [', 1)[0]})"

        rec = by["VPL, recommended"]
        stab = "" if rec.stability != rec.stability else f" / {100 * rec.stability:.1f} %"
        body.append((bed, f"{100 * rec.scene:.1f} %{stab}",
                     f"{100 * by['VPL, recommended with N_VQ=1'].scene:.1f} %",
                     f"{100 * by[next(k for k in by if k.startswith('VPL, the paper'))].scene:.1f} %",
                     best("raw"), best("features")))
    bl.table(head, body)


def main():
    p = bl.parser(__doc__.splitlines()[0], 1)
    p.add_argument("--beds", default=",".join(BEDS),
                   help=f"comma-separated test beds (default: {','.join(BEDS)})")
    p.add_argument("--n-jobs", type=int, default=2, help="folds in parallel (default 2)")
    p.add_argument("--tune", action="store_true",
                   help="run the nested cross-validation of evaluate --tune instead")
    args = p.parse_args()
    bl.finish_args(args, 1)
    t0 = time.perf_counter()
    bl.print_header("Descriptors: the recommended configuration against fair baselines", args)
    print(f"recommended: {PRESETS['recommended']}\n")
    if args.tune:
        for name in args.beds.split(","):
            tune_bed(name.strip(), args)
        bl.print_footer(t0)
        return
    all_results = {}
    for name in args.beds.split(","):
        all_results[name] = run_bed(name.strip(), args)
    print("## summary (gesture + object; VPL recommended: / stability where the set has it)\n")
    summary(all_results)
    bl.print_footer(t0)


if __name__ == "__main__":
    main()
