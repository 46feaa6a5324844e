"""Open set (issue 21): which novelty score tells the windows of known classes from windows
of things never taught, and how the live loop's calibrated rejection does.

Beds (known = the classes trained; unknown = what the model never saw):

- ``real``: known = the paper-like mixed domain of ../shared/data (6 LSA16 handshapes x 50
  + 5 COIL-100 objects x 12 poses, ``_benchlib.mixed_domain``); unknown = the other 10
  LSA16 handshapes (``hands``, reported beside: close to the known ones), COIL-100 objects
  3..50 not trained (``objects``), COIL-20 (``coil20``), drawn faces (``faces``), textures
  (gratings, checkers, blobs: ``textures``), noise (``noise``) and blank views (``blank``);
- ``sim``: known = the demo's simulated set (130 gestures + the grasps of four parts, seed
  0; ``vplnet demo``'s cache) without the rhomb; unknown = the rhomb's grasps (``part``),
  the empty table under the hand camera (``empty``), noise and blank views.

Protocol: ``--folds`` stratified folds of the known set; each fold's model (both presets)
is trained on the other folds and calibrated on them only (``vplnet.live.calibrate(model,
X_train, Y_train)``, inner 5-fold, as ``vplnet live --calibrate`` does); its held-out fold
is the known test, every unknown window is scored by every fold's model (the figures are
pooled over the folds).

Scores (higher = more novel):

- ``likelihood``: :meth:`~vplnet.HandCameraClassifier.novelty_score` (the cells as a
  mixture of probabilistic PCA: minus the log-density per feature; the live rule with
  ``calibrate(..., score="likelihood")``);
- ``best cell``: the same with the best cell's log-density instead of the mixture;
- ``dist+err``: the old rejection, ``max(distance / t_d, error / t_e)`` with ``t_d``,
  ``t_e`` the calibration's out-of-fold 99 % quantiles (reject when > 1.25);
- ``distance``, ``error``: each alone (``error``, the reconstruction error, is the live
  loop's default rule: ``calibrate``'s ``score="error"``);
- ``margin``: minus the scene margin;
- ``kNN-5``: the anchor, the mean distance to the 5 nearest training windows in the
  model's descriptor space (HOG for the recommended preset, grey values for the paper's).

For each: AUROC of known (held-out) against each unknown set, and the false acceptance of
that set at the threshold that accepts 99 % and 95 % of the held-out known windows.  Then
the calibrated :class:`~vplnet.live.Decider` (``calibrate``'s default acceptance 0.99 and
its margin): the share of held-out known windows it accepts and of each unknown set.

    python benchmarks/bench_openset.py [--beds real,sim] [--presets paper,recommended]
                                       [--folds 5] [--n-unknown 150] [--seed 0] [--quick]

``--quick``: 3 folds, 60 windows per unknown set (a smoke run, about a minute).
"""

from __future__ import annotations

import os
import sys
import time

import _benchlib as bl
import numpy as np

GOAL_KNOWN, GOAL_FA, GOAL_AUROC = 0.97, 0.05, 0.97
GOAL_SETS = ("objects", "coil20", "faces", "textures", "noise", "blank", "part", "empty")
LIVE = "error"  # the score of calibrate's default rule
SCORES = ("likelihood", "best cell", "dist+err", "distance", "error", "margin",
          "kNN-5")


# -- unknown windows you can make ---------------------------------------------------------


def _grid(shape=bl.WINDOW_SHAPE):
    h, w = shape
    return np.mgrid[0:h, 0:w].astype(np.float64) / max(h, w)


def faces(n, rng, shape=bl.WINDOW_SHAPE):
    """Drawn faces: a bright oval head on a dark or mid background, two eyes, brows, a
    nose and a mouth, at random sizes, positions, contrasts and blur."""
    import scipy.ndimage as ndi

    yy, xx = _grid(shape)
    out = np.empty((n, *shape), dtype=np.float32)
    for i in range(n):
        cy, cx = 0.36 + rng.uniform(-0.06, 0.06), 0.5 + rng.uniform(-0.1, 0.1)
        ry, rx = rng.uniform(0.22, 0.32), rng.uniform(0.16, 0.24)
        skin, bg = rng.uniform(0.5, 0.9), rng.uniform(0.0, 0.4)
        img = np.full(shape, bg)
        head = ((yy - cy) / ry) ** 2 + ((xx - cx) / rx) ** 2 < 1
        img[head] = skin
        dark = skin - rng.uniform(0.3, 0.5)
        for side in (-1, 1):
            ex, ey = cx + side * rx * 0.42, cy - ry * 0.2
            img[((yy - ey) / (ry * 0.1)) ** 2 + ((xx - ex) / (rx * 0.16)) ** 2 < 1] = dark
            img[(np.abs(yy - (ey - ry * 0.2)) < ry * 0.04)
                & (np.abs(xx - ex) < rx * 0.22)] = dark
        img[(np.abs(xx - cx) < rx * 0.06) & (yy > cy - ry * 0.05) & (yy < cy + ry * 0.3)] = (
            skin - 0.15)
        mouth = (np.abs(yy - (cy + ry * 0.55 + 0.05 * ((xx - cx) / rx) ** 2)) < ry * 0.05) & (
            np.abs(xx - cx) < rx * 0.45)
        img[mouth] = dark
        img = ndi.gaussian_filter(img, rng.uniform(0.3, 1.5))
        out[i] = np.clip(img + rng.normal(0, 0.02, shape), 0, 1)
    return out.reshape(n, -1)


def textures(n, rng, shape=bl.WINDOW_SHAPE):
    """Textures: sine gratings, checkerboards and smoothed-noise blobs, a third each."""
    import scipy.ndimage as ndi

    yy, xx = _grid(shape)
    out = np.empty((n, *shape), dtype=np.float32)
    for i in range(n):
        kind = i % 3
        if kind == 0:
            th, f = rng.uniform(0, np.pi), rng.uniform(4, 30)
            img = 0.5 + 0.5 * np.sin(2 * np.pi * f * (np.cos(th) * xx + np.sin(th) * yy)
                                     + rng.uniform(0, 6.3))
        elif kind == 1:
            k = rng.uniform(4, 20)
            img = ((np.floor(k * xx + rng.uniform()) + np.floor(k * yy + rng.uniform())) % 2)
        else:
            img = ndi.gaussian_filter(rng.normal(size=shape), rng.uniform(1, 6))
            img = (img - img.min()) / max(np.ptp(img), 1e-9)
        lo, hi = sorted(rng.uniform(0, 1, 2))
        out[i] = lo + (hi - lo + 0.2) * img
    return np.clip(out, 0, 1).reshape(n, -1)


def noise(n, rng, shape=bl.WINDOW_SHAPE):
    """Noise: uniform, Gaussian about a random grey, and salt and pepper, a third each."""
    size = shape[0] * shape[1]
    out = np.empty((n, size), dtype=np.float32)
    for i in range(n):
        kind = i % 3
        if kind == 0:
            out[i] = rng.uniform(0, 1, size)
        elif kind == 1:
            out[i] = rng.uniform(0.2, 0.8) + rng.normal(0, rng.uniform(0.05, 0.3), size)
        else:
            out[i] = (rng.uniform(size=size) < rng.uniform(0.05, 0.5)).astype(np.float32)
    return np.clip(out, 0, 1)


def blank(n, rng, shape=bl.WINDOW_SHAPE):
    """Blank views: constant grey levels from black to white, with a little sensor noise
    on half of them."""
    size = shape[0] * shape[1]
    levels = np.linspace(0, 1, n)
    out = np.repeat(levels[:, None], size, axis=1).astype(np.float32)
    out[1::2] += rng.normal(0, 0.01, (len(out[1::2]), size)).astype(np.float32)
    return np.clip(out, 0, 1)


# -- beds --------------------------------------------------------------------------------


def _sample(X, n, rng):
    return X if len(X) <= n else X[np.sort(rng.choice(len(X), n, replace=False))]


def real_bed(n_unknown, rng):
    """``(X, Y, {name: X_unknown})`` of the ``real`` bed."""
    from vplnet.data import Window, load_image_set

    known = bl.mixed_domain(object_pose_step=30)
    X, Y = known.windows(Window()), known.targets
    lsa = load_image_set(bl.DATA_DIR / "lsa16", columns={"gesture": "class_name"},
                         verify=False)
    hands = lsa.select(np.flatnonzero(~np.isin(lsa.targets[:, 0], bl.MIXED_GESTURES)))
    hands = hands.select(np.sort(rng.choice(len(hands), min(n_unknown, len(hands)),
                                            replace=False)))
    coil = load_image_set(bl.DATA_DIR / "coil100_a",
                          columns={"object": "object", "pose": "angle_deg"}, verify=False)
    other = np.flatnonzero(~np.isin(coil.targets[:, 1], bl.MIXED_OBJECTS)
                           & (coil.poses % 30 == 0))
    objects = coil.select(np.sort(rng.choice(other, min(n_unknown, len(other)), replace=False)))
    c20, _, _ = bl.load_coil20_windows()
    unknown = {
        "hands": hands.windows(Window()),
        "objects": objects.windows(Window()),
        "coil20": _sample(c20, n_unknown, rng),
        "faces": faces(n_unknown, rng),
        "textures": textures(n_unknown, rng),
        "noise": noise(n_unknown, rng),
        "blank": blank(min(n_unknown, 40), rng),
    }
    return X, Y, unknown


def empty_table(n, rng):
    """Windows of the simulator's empty table under the hand camera (the base moved and
    turned a little, as the live source's empty view and a bit around it)."""
    from vplnet.data import Window
    from vplnet.sim import GESTURE_HEIGHT, HandCameraScene

    out = []
    with HandCameraScene() as scene:
        for _ in range(n):
            scene.reset()
            scene.set_base(float(rng.uniform(-0.05, 0.05)), float(rng.uniform(-0.05, 0.05)),
                           float(rng.uniform(0.2, GESTURE_HEIGHT)), float(rng.uniform(0, 180)))
            out.append(Window().apply(scene.render()).ravel())
    return np.asarray(out, dtype=np.float32)


def sim_bed(n_unknown, rng):
    os.environ.setdefault("VPLNET_CACHE_DIR", os.path.expanduser("~/.cache/vplnet"))
    from vplnet.data import Window, load_image_set
    from vplnet.sim import cached_set

    s = load_image_set(cached_set(130, 60, seed=0).folder)
    X, Y = s.windows(Window()), s.targets
    part = Y[:, 1] == "rhomb"
    unknown = {"part": X[part], "empty": empty_table(min(n_unknown, 60), rng),
               "noise": noise(n_unknown, rng), "blank": blank(min(n_unknown, 40), rng)}
    return X[~part], Y[~part], unknown


# -- scores --------------------------------------------------------------------------------


def knn_distance(F_train, F, k=5):
    """Mean Euclidean distance of every row of ``F`` to its ``k`` nearest rows of
    ``F_train``."""
    Ft = np.asarray(F_train, dtype=np.float64)
    sq = np.einsum("ij,ij->i", Ft, Ft)
    out = np.empty(len(F))
    for start in range(0, len(F), 256):
        B = np.asarray(F[start:start + 256], dtype=np.float64)
        d2 = np.einsum("ij,ij->i", B, B)[:, None] - 2 * B @ Ft.T + sq[None]
        part = np.partition(np.maximum(d2, 0), k - 1, axis=1)[:, :k]
        out[start:start + 256] = np.sqrt(part).mean(axis=1)
    return out


def scores_of(model, cal, F_train, X):
    """``{score name: values}`` of windows ``X`` under a fold's ``model``."""
    F = model.describe(X)
    r = model._recognition(model._channels(F))
    L = model._cell_log_likelihoods(F)
    prior = np.log(model.cell_sizes_ / model.cell_sizes_.sum())
    dist = model._reference_distance(F)
    err = np.asarray(model._reconstruction_error(F), dtype=np.float64)
    # both the 99 % quantiles of the out-of-fold values (the error rule's threshold is the
    # acceptance quantile itself, 0.99 by default; the old rule's is slack x the quantile)
    t_d = cal.distance_threshold / cal.slack
    t_e = cal.error_threshold if cal.method == "error" else cal.error_threshold / cal.slack
    return {"likelihood": model._novelty_score(F),
            "best cell": -(L + prior).max(axis=1) / F.shape[1],
            "dist+err": np.maximum(dist / t_d, err / t_e),
            "distance": dist, "error": err,
            "margin": -np.minimum(r.margin, 1e9),
            "kNN-5": knn_distance(F_train, F)}


def auroc(known, unknown):
    from sklearn.metrics import roc_auc_score

    y = np.r_[np.zeros(len(known)), np.ones(len(unknown))]
    return float(roc_auc_score(y, np.r_[known, unknown]))


def false_acceptance(known, unknown, acceptance):
    """Share of ``unknown`` at or below the threshold that accepts ``acceptance`` of
    ``known``."""
    return float(np.mean(unknown <= np.quantile(known, acceptance)))


def run_bed(name, args, rng):
    from sklearn.base import clone
    from sklearn.model_selection import StratifiedKFold

    from vplnet import make_classifier
    from vplnet.evaluation import scene_labels
    from vplnet.live import Decider, calibrate

    t0 = time.perf_counter()
    X, Y, unknown = (real_bed if name == "real" else sim_bed)(args.n_unknown, rng)
    print(f"\n== bed {name}: {len(X)} known windows "
          f"({len(set(scene_labels(Y)))} classes); unknown: "
          + ", ".join(f"{k} {len(v)}" for k, v in unknown.items())
          + f" (loaded in {time.perf_counter() - t0:.1f} s)", flush=True)
    labels = scene_labels(Y)
    folds = StratifiedKFold(args.folds, shuffle=True, random_state=args.seed)
    results = {}
    for preset in args.presets:
        t1 = time.perf_counter()
        proto = make_classifier(preset, random_state=args.seed)
        known_s = {s: [] for s in SCORES}
        unk_s = {u: {s: [] for s in SCORES} for u in unknown}
        acc_known, right, acc_unk = [], [], {u: [] for u in unknown}
        for train, test in folds.split(X, labels):
            model = clone(proto).fit(X[train], Y[train])
            cal = calibrate(model, X[train], Y[train], random_state=args.seed)
            F_train = model.describe(X[train])
            for s, v in scores_of(model, cal, F_train, X[test]).items():
                known_s[s].append(v)
            dec = Decider(model, calibration=cal)
            ok, _ = dec.judge(X[test])
            acc_known.append(ok)
            pred = scene_labels(model.predict(X[test]))
            right.append(pred == labels[test])
            for u, Xu in unknown.items():
                for s, v in scores_of(model, cal, F_train, Xu).items():
                    unk_s[u][s].append(v)
                acc_unk[u].append(dec.judge(Xu)[0])
        known_s = {s: np.concatenate(v) for s, v in known_s.items()}
        unk_s = {u: {s: np.concatenate(v) for s, v in d.items()} for u, d in unk_s.items()}
        acc_known, right = np.concatenate(acc_known), np.concatenate(right)
        acc_unk = {u: float(np.mean(np.concatenate(v))) for u, v in acc_unk.items()}
        results[preset] = (known_s, unk_s, acc_known, right, acc_unk)
        print(f"-- {preset}: {args.folds} folds in {time.perf_counter() - t1:.1f} s",
              flush=True)
        report(name, preset, known_s, unk_s, acc_known, right, acc_unk)
    return results


def report(bed, preset, known_s, unk_s, acc_known, right, acc_unk):
    sets = list(unk_s)
    for metric in ("AUROC", "FA@99", "FA@95"):
        rows = []
        for s in SCORES:
            row = [s]
            for u in sets:
                k, v = known_s[s], unk_s[u][s]
                x = (auroc(k, v) if metric == "AUROC"
                     else false_acceptance(k, v, 0.99 if metric == "FA@99" else 0.95))
                row.append(f"{x:.3f}" if metric == "AUROC" else f"{100 * x:.1f}")
            rows.append(row)
        title = {"AUROC": "AUROC (known held-out vs each unknown set)",
                 "FA@99": "false acceptance % at 99 % known acceptance",
                 "FA@95": "false acceptance % at 95 % known acceptance"}[metric]
        print(f"\n[{bed} / {preset}] {title}")
        bl.table(["score", *sets], rows)
    print(f"\n[{bed} / {preset}] calibrated Decider (acceptance=0.99, margin per model): "
          f"known accepted {100 * acc_known.mean():.1f} % "
          f"(accepted and right {100 * np.mean(acc_known & right):.1f} %, "
          f"wrong among accepted {100 * np.mean(~right[acc_known]):.1f} %); "
          "unknown accepted: "
          + ", ".join(f"{u} {100 * a:.1f} %" for u, a in acc_unk.items()))
    goal_sets = [u for u in acc_unk if u in GOAL_SETS]
    bl.goal(f"{bed}/{preset}: known accepted >= {100 * GOAL_KNOWN:.0f} %",
            acc_known.mean() >= GOAL_KNOWN, f"{100 * acc_known.mean():.1f} %")
    worst = max(goal_sets, key=lambda u: acc_unk[u])
    bl.goal(f"{bed}/{preset}: false acceptance <= {100 * GOAL_FA:.0f} % on "
            + ",".join(goal_sets), acc_unk[worst] <= GOAL_FA,
            f"worst {worst} {100 * acc_unk[worst]:.1f} %")
    au = {u: auroc(known_s[LIVE], unk_s[u][LIVE]) for u in goal_sets}
    kn = {u: auroc(known_s["kNN-5"], unk_s[u]["kNN-5"]) for u in goal_sets}
    low = min(au, key=au.get)
    bl.goal(f"{bed}/{preset}: {LIVE} AUROC >= {GOAL_AUROC}", au[low] >= GOAL_AUROC,
            f"lowest {low} {au[low]:.3f}")
    behind = [u for u in goal_sets if au[u] < kn[u]]
    bl.goal(f"{bed}/{preset}: {LIVE} AUROC ahead of kNN-5 on every set", not behind,
            "behind on " + (", ".join(f"{u} {au[u]:.3f} < {kn[u]:.3f}" for u in behind)
                            if behind else "none"))


def main():
    p = bl.parser(__doc__.split("\n\n")[0], 1)
    p.add_argument("--beds", default="real,sim")
    p.add_argument("--presets", default="paper,recommended")
    p.add_argument("--folds", type=int, default=5)
    p.add_argument("--n-unknown", type=int, default=150)
    args = bl.finish_args(p.parse_args(), 1)
    args.presets = [s for s in args.presets.split(",") if s]
    if args.quick:
        args.folds, args.n_unknown = 3, 60
    t_start = time.perf_counter()
    bl.print_header("open set: novelty scores and the calibrated rejection", args)
    rng = np.random.default_rng(args.seed)
    for bed in [b for b in args.beds.split(",") if b]:
        if bed not in ("real", "sim"):
            sys.exit(f"--beds: unknown bed {bed!r}; expected real, sim")
        run_bed(bed, args, rng)
    bl.print_footer(t_start)


if __name__ == "__main__":
    main()
