"""Benchmark: the stability label on the simulated demo set, the paper's and the physical one.

The simulated set of ``vplnet demo`` (130 gestures + 60 grasps, 162 x 118 -> ``Window()``
81 x 59, generated once into the demo's cache) carries two stability labels per grasp:
``stability``, the paper's (judged from how the fingers sit on the part when the picture is
taken, ``vplnet.sim._configuration``), and ``outcome``, the physical outcome of lifting and
shaking.  For each seed, leave-one-out on all 190 windows, every classifier trained and
scored on the label of its column:

* ``HandCameraClassifier`` VPL (N_VQ=12, N_PCA=8, N_LLM=20) and plain PCA (N_VQ=1), on the
  raw windows and on HOG features (9 orientations, 8 x 8 cells, 2 x 2 blocks, L2-Hys: the
  compiled ``vplnet.features.HOG``, checked against ``skimage.feature.hog``, or skimage's
  own where it is missing) -- gesture+object and stability as in the paper's table
  (stability on the grasp windows recognised as an object);
* for scale, on the 60 grasp windows alone (stability only, leave-one-out): the majority
  class, raw-pixel 1-NN and HOG + logistic regression, and, without the picture, a random
  forest on each grasp's drawn parameters (offset, yaw error, part).

``--seeds 0 1 2 3 --train-seeds 0 1 2 3`` instead fits each classifier once on all windows of
the other three seeds' sets (570 windows, 180 grasps: three times leave-one-out's) and scores
it on the held-out seed's set, for each seed.

Run ``python benchmarks/bench_stability.py --seeds 0 1`` (``--quick``: the demo's --quick
set, a smoke run); ``--sheet docs/figures/sim_stability.png`` writes the contact sheet of the
paper's label instead, ``--distribution --seeds 0 1 2 3`` prints the labels' class counts.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _benchlib as bl

os.environ.setdefault("MUJOCO_GL", "egl")

LABELS = ("stable", "semi-stable", "unstable")
HOG_PARAMS = {"orientations": 9, "pixels_per_cell": (8, 8), "cells_per_block": (2, 2),
              "block_norm": "L2-Hys"}


def sim_set(seed, quick):
    """The demo's set for ``seed`` (from its cache; generated there if missing):
    (X, paper targets, outcome targets, folder)."""
    from vplnet.cli._common import FULL_SET, QUICK_SET
    from vplnet.data import Window, load_image_set
    from vplnet.sim import cached_set

    sizes = QUICK_SET if quick else FULL_SET
    folder = cached_set(sizes["n_gestures"], sizes["n_grasps"], seed=seed, size=(162, 118),
                        on_generate=lambda f: print(f"generating {f} ...", flush=True)).folder
    data = load_image_set(folder)
    outcome = load_image_set(folder, columns={"stability": "outcome"}, verify=False)
    return data.windows(Window()), data.targets, outcome.targets, folder


def hog_features(X):
    """HOG of every 59 x 81 window: (features, which implementation)."""
    from skimage.feature import hog

    def sk(rows):
        return np.array([hog(x.reshape(bl.WINDOW_SHAPE), **HOG_PARAMS) for x in rows],
                        dtype=np.float32)

    try:
        from vplnet.features import HOG
    except ImportError:
        return sk(X), "skimage.feature.hog (vplnet.features.HOG missing)"
    F = HOG(**HOG_PARAMS).fit_transform(X)
    ref = sk(X[:20])
    err = float(np.abs(F[:20] - ref).max())
    if F.shape[1] != ref.shape[1] or err > 1e-5:
        return sk(X), f"skimage.feature.hog (vplnet.features.HOG differs by {err:.2g})"
    return np.asarray(F, dtype=np.float32), (f"vplnet.features.HOG (max |diff| to skimage "
                                             f"{err:.1g} on 20 windows)")


def grasp_parameters(folder):
    """Per grasp window, in file order: (dx, dy) mm, yaw error deg, the part one-hot (x20)."""
    import json

    from vplnet.sim import OBJECTS

    recs = [json.loads(line) for line in (folder / "scene.jsonl").read_text().splitlines()]
    return np.array([[1000 * r["dx"], 1000 * r["dy"], r["yaw_error"]]
                     + [20.0 * (r["object"] == o) for o in OBJECTS]
                     for r in recs if r["kind"] == "grasp"])


def grasp_baselines(X, F, y, P):
    """Stability-only leave-one-out on the grasp windows: {name: rate}."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.model_selection import LeaveOneOut, cross_val_predict
    from sklearn.neighbors import KNeighborsClassifier
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    values, counts = np.unique(y, return_counts=True)
    out = {"majority class": float(counts.max() / len(y))}
    loo = LeaveOneOut()
    nn = cross_val_predict(KNeighborsClassifier(1), X, y, cv=loo)
    out["raw 1-NN"] = float((nn == y).mean())
    lr = make_pipeline(StandardScaler(), LogisticRegression(max_iter=2000))
    out["HOG + logistic regression"] = float(
        (cross_val_predict(lr, F, y, cv=loo) == y).mean())
    from sklearn.ensemble import RandomForestClassifier

    rf = RandomForestClassifier(300, random_state=0)
    out["no picture: the grasp's offset, yaw error, part + random forest"] = float(
        (cross_val_predict(rf, P, y, cv=loo) == y).mean())
    return out


def contact_sheet(folder, path, per_class=8):
    """The first ``per_class`` grasp pictures of each class of the paper's label, one row per
    class, written to ``path`` (PNG), with each picture's outcome under it."""
    import csv

    from PIL import Image, ImageDraw

    with open(folder / "labels.csv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["object"]]
    w, h, left, foot = 162, 118, 80, 14
    sheet = Image.new("RGB", (left + per_class * (w + 2), len(LABELS) * (h + foot + 2)),
                      "white")
    draw = ImageDraw.Draw(sheet)
    for k, label in enumerate(LABELS):
        y = k * (h + foot + 2)
        draw.text((4, y + h // 2 - 6), label, fill="black")
        for j, r in enumerate([r for r in rows if r["stability"] == label][:per_class]):
            with Image.open(folder / r["file"]) as im:
                sheet.paste(im.convert("RGB").resize((w, h)), (left + j * (w + 2), y))
            draw.text((left + j * (w + 2) + 2, y + h + 1), f"outcome: {r['outcome']}",
                      fill="black")
    sheet.save(path)
    print(f"contact sheet of the paper's label: {path}")


def distribution(seeds, quick):
    """Print the class counts of both labels per seed and per part, and the cross table."""
    per_part, cross, rows = {}, np.zeros((3, 3), int), []
    for seed in seeds:
        _, Y, Y_out, _ = sim_set(seed, quick)
        g = Y[:, 1] != ""
        rows.append([seed] + [" / ".join(str(int((T[g, 2] == k).sum())) for k in LABELS)
                              for T in (Y, Y_out)])
        for obj, a, b in zip(Y[g, 1], Y[g, 2], Y_out[g, 2]):
            per_part.setdefault(obj, np.zeros((2, 3), int))
            per_part[obj][0, LABELS.index(a)] += 1
            per_part[obj][1, LABELS.index(b)] += 1
            cross[LABELS.index(a), LABELS.index(b)] += 1
    print("## class counts (stable / semi-stable / unstable)")
    bl.table(["seed", "paper's label (stability)", "outcome"], rows)
    bl.table(["part", "paper's label", "outcome"],
             [[k, " / ".join(map(str, v[0])), " / ".join(map(str, v[1]))]
              for k, v in per_part.items()])
    print("paper's label (rows) against the outcome (columns):")
    bl.table(["", *LABELS], [[LABELS[i], *map(str, cross[i])] for i in range(3)])


def more_data(seeds, train_seeds, quick):
    """VPL and plain PCA, raw and HOG, fitted on all windows of the ``train_seeds`` sets but
    the test seed's, and scored on each ``seeds`` set (independent draws), on both labels."""
    from vplnet import HandCameraClassifier
    from vplnet.evaluation import ResultRow

    sets = {s: sim_set(s, quick) for s in sorted(set(seeds) | set(train_seeds))}
    feats = {s: hog_features(v[0])[0] for s, v in sets.items()}
    rows, sums = [], {}
    for seed in seeds:
        tr = [s for s in train_seeds if s != seed]
        X, Y, Y_out, _ = sets[seed]
        Ytr = np.concatenate([sets[s][1] for s in tr])
        Otr = np.concatenate([sets[s][2] for s in tr])
        for feat, Xtr, Xte in (("raw", np.concatenate([sets[s][0] for s in tr]), X),
                               ("HOG", np.concatenate([feats[s] for s in tr]), feats[seed])):
            for label, n_vq in (("VPL (12, 8, 20)", 12), ("plain PCA (N_VQ = 1)", 1)):
                cells = []
                for T_tr, T_te in ((Ytr, Y), (Otr, Y_out)):
                    est = HandCameraClassifier(n_vq, 8, 20, random_state=seed).fit(Xtr, T_tr)
                    cells.append(ResultRow.from_predictions(label, T_te, est.predict(Xte)))
                v = (cells[0].scene, cells[0].stability, cells[1].stability)
                sums.setdefault((feat, label), []).append(v)
                rows.append([seed, ", ".join(map(str, tr)), f"{len(Xtr)} ("
                             f"{int((Ytr[:, 1] != '').sum())} grasps)", feat, label,
                             *(f"{100 * x:.1f} %" for x in v)])
    head = ["features", "classifier", "gesture+object", "stability (paper's label)",
            "stability (outcome)"]
    print("## fitted once on other seeds' sets, scored on each test seed's set")
    bl.table(["test seed", "trained on seeds", "windows", *head], rows)
    if len(seeds) > 1:
        print(f"## mean over test seeds {', '.join(map(str, seeds))}")
        bl.table(head, [[f, c, *(f"{100 * x:.1f} %" for x in np.mean(v, axis=0))]
                        for (f, c), v in sums.items()])


def main():
    p = bl.parser(__doc__.splitlines()[0], default_repeats=1)
    p.add_argument("--seeds", type=int, nargs="+", default=[0],
                   help="seeds of the simulated set and the classifiers (default: 0)")
    p.add_argument("--n-jobs", type=int, default=2, help="leave-one-out folds in parallel")
    p.add_argument("--distribution", action="store_true",
                   help="only print the class counts of both labels over --seeds (per seed, "
                        "per part, one against the other) and stop")
    p.add_argument("--train-seeds", type=int, nargs="+", default=None, metavar="S",
                   help="only fit once on all windows of these seeds' sets (but the test "
                        "seed's) and score on each --seeds set (more training grasps than "
                        "leave-one-out has), and stop")
    p.add_argument("--sheet", metavar="PNG", default=None,
                   help="only write the contact sheet of the first seed's set (8 pictures "
                        "per class of the paper's label, the outcome under each) and stop")
    args = bl.finish_args(p.parse_args(), default_repeats=1)
    t_start = time.perf_counter()
    if args.distribution:
        bl.print_header("class counts of the two stability labels", args)
        distribution(args.seeds, args.quick)
        return
    if args.train_seeds:
        bl.print_header("the stability labels with more training grasps", args)
        more_data(args.seeds, args.train_seeds, args.quick)
        bl.print_footer(t_start)
        return
    if args.sheet:
        contact_sheet(sim_set(args.seeds[0], args.quick)[3], Path(args.sheet))
        return
    bl.print_header("the stability label on the simulated demo set (leave-one-out)", args)

    from vplnet import HandCameraClassifier
    from vplnet.evaluation import paper_table

    summary = []
    for seed in args.seeds:
        X, Y, Y_out, folder = sim_set(seed, args.quick)
        F, hog_impl = hog_features(X)
        grasp = Y[:, 1] != ""
        print(f"## seed {seed}: {len(X)} windows ({int((~grasp).sum())} gestures, "
              f"{int(grasp.sum())} grasps), {folder}")
        print(f"HOG: {hog_impl}; {F.shape[1]} features")
        for name, T in (("paper's label (stability)", Y), ("outcome", Y_out)):
            c = [int((T[grasp, 2] == k).sum()) for k in LABELS]
            print(f"  {name}: {c[0]} stable, {c[1]} semi-stable, {c[2]} unstable")
        both = [int(((Y[grasp, 2] == a) & (Y_out[grasp, 2] == b)).sum())
                for a in LABELS for b in LABELS]
        print("  paper's label (rows) x outcome (columns), stable / semi / unstable: "
              + " | ".join(" ".join(f"{v:2d}" for v in both[3 * k:3 * k + 3])
                           for k in range(3)))
        print()
        rows = []
        for feat, data in (("raw", X), ("HOG", F)):
            for label, params in (("VPL (12, 8, 20)", {"n_vq": 12}),
                                  ("plain PCA (N_VQ = 1)", {"n_vq": 1})):
                est = HandCameraClassifier(n_pca=8, n_llm=20, random_state=seed, **params)
                cells = []
                for T in (Y, Y_out):
                    t0 = time.perf_counter()
                    r = paper_table(data, T, estimators=[(label, est)],
                                    n_jobs=args.n_jobs)[0]
                    cells.append((r, time.perf_counter() - t0))
                (rp, tp), (ro, to) = cells
                rows.append([feat, label, f"{100 * rp.scene:.1f} %",
                             f"{100 * rp.stability:.1f} %", f"{100 * ro.stability:.1f} %",
                             f"{rp.n_stability}/{int(grasp.sum())}",
                             f"{tp + to:.0f} s"])
                summary.append((seed, feat, label, rp.scene, rp.stability, ro.stability))
                print(f"  {feat} {label}: {100 * rp.scene:.1f} % / {100 * rp.stability:.1f} %"
                      f" (outcome {100 * ro.stability:.1f} %)", flush=True)
        P = grasp_parameters(folder)
        base_p = grasp_baselines(X[grasp], F[grasp], Y[grasp, 2], P)
        base_o = grasp_baselines(X[grasp], F[grasp], Y_out[grasp, 2], P)
        for k in base_p:
            rows.append(["raw" if "raw" in k else "HOG" if "HOG" in k else "-",
                         f"{k} (grasp windows only)", "-", f"{100 * base_p[k]:.1f} %",
                         f"{100 * base_o[k]:.1f} %", f"{int(grasp.sum())}/{int(grasp.sum())}",
                         "-"])
        print()
        bl.table(["features", "classifier", "gesture+object", "stability (paper's label)",
                  "stability (outcome)", "stability on", "time"], rows)
    if len(args.seeds) > 1:
        print("## mean over seeds " + ", ".join(map(str, args.seeds)))
        rows = []
        for feat in ("raw", "HOG"):
            for label in ("VPL (12, 8, 20)", "plain PCA (N_VQ = 1)"):
                v = np.array([s[3:] for s in summary if s[1] == feat and s[2] == label])
                rows.append([feat, label] + [f"{100 * m:.1f} %" for m in v.mean(axis=0)])
        bl.table(["features", "classifier", "gesture+object", "stability (paper's label)",
                  "stability (outcome)"], rows)
    bl.print_footer(t_start)


if __name__ == "__main__":
    main()
