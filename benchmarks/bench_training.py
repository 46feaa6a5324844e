"""Training speed of VPLClassifier(12, 8, 20) at the paper's scale (190 windows of 81 x 59).

Sections (``--sections``, default all; medians over ``--repeats``, same run):

``kernels``
    The numba kernels of ``vplnet.nets._kernels`` against a per-sample numpy
    loop of the same arithmetic, for one WTA pass (12 nodes, 2 epochs) and one
    GHA pass (8 components, 1 epoch) over the 190 windows, in full 4779-D
    and in the 190-D span coordinates the library actually runs them in.
``breakdown``
    One fit split into its stages -- VQ, the cells' PCA nets, the cells' LLM
    experts -- by timing the public estimators (``AEVQuantizer``,
    ``SangerPCA``, ``LocalLinearMap``) on the same cells, with the seeds
    ``VPLClassifier`` derives; plus a cProfile of one whole fit.
``fit``
    One fit, exact solvers (``pca_solver="exact", llm_solver="lstsq"``, the
    defaults) and paper-faithful ones (``"gha"``, ``"online"``), against a
    scikit-learn ``PCA(50) + SVC`` fit.
``loo``
    A whole leave-one-out (190 fits + predictions, sequential) of the same
    three, interleaved fold by fold so load bursts hit all three alike.  Goals: exact-solver LOO
    within 3x of the PCA(50)+SVC LOO; GHA LOO within 3 minutes on 2 cores.
    ``--quick`` runs every 10th fold (19) and extrapolates to 190.
``scaling`` (opt-in: not in the default sections; ``--sections all`` runs all five)
    Fit time and peak memory from 1,000 to 100,000 windows (``--sizes``, default
    1000,4000,16000,64000,100000; 1000,4000,16000 with ``--quick``), issue 13's goals.
    The windows are resampled with jitter (``_benchlib.jittered_batch``: shift, gain,
    offset, noise) from all 1440 COIL-20 windows, labels the COIL object, float32, built
    4096 rows at a time into one preallocated (n, 4779) matrix (100,000 windows: 1.9 GB),
    the same data (seed ``--seed``) for every configuration of a size; each fitted VPL is
    then scored on 4,000 fresh jittered windows (held out).  Timed: the paper's
    ``VPLClassifier(12, 8, 20)`` on the raw windows (the goals are about it),
    ``make_classifier("recommended")`` (HOG + VPL; reported, no goal) and, at
    ``--sklearn-sizes`` (default 16000,64000), the scikit-learn pipeline a user would build
    instead: ``MiniBatchKMeans(12)`` on X, then a ``PCA(8)`` per cluster, timed together.
    Every measurement runs in a fresh process (this script with a hidden ``--_child``), which
    builds the data, warms up with an untimed fit of the same configuration on the first 256
    windows (numba cache, BLAS), resets the peak-memory mark (``/proc/self/clear_refs``) and
    times ``fit``.  Peak RSS is ``VmHWM`` of /proc/self/status -- the process's resident peak
    from the reset to the end of ``fit``, so with X itself and the interpreter, without the
    data generation's temporaries; not ``ru_maxrss``, which in a spawned child starts at
    the parent's resident memory.  A child running past ``--child-timeout`` (default 900 s,
    data generation included) is killed and reported as such.  Medians over
    ``--scaling-repeats`` (default 1), interleaved configuration by configuration.  Goals:
    time per window at the largest size <= 1.5 x at the smallest; the paper's VPL no slower
    than the scikit-learn pipeline at 16,000 and 64,000; 100,000 windows in <= 60 s; peak
    RSS <= 2 x the input matrix at the largest size.  ``--json PATH`` writes every
    measurement (rewritten atomically after each one, so an interrupted run keeps its rows).

``threads`` (opt-in)
    Why a fit runs with one BLAS thread at every size: the paper's fit and the
    recommended preset's on the 190 windows and on ``--thread-sizes`` jittered windows
    (default 4000,16000), with the library's one thread and with two (its
    ``threadpool_limits`` replaced by a limit of 2), interleaved, medians of ``--repeats``.

Data (the other sections): COIL-20 objects 1-10 x 19 poses (0, 3, 7, ..., 68 of 72),
resized to 59 x 81, float32 in [0, 1].

    python benchmarks/bench_training.py [--quick] [--repeats N] [--loo-repeats N]
                                        [--sections kernels,breakdown,fit,loo,scaling|all]
    python benchmarks/bench_training.py --sections scaling [--sizes 1000,4000,...]
        [--sklearn-sizes 16000,64000] [--scaling-repeats N] [--child-timeout S] [--json PATH]
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import io
import json
import os
import pstats
import subprocess
import sys
import time

import numpy as np
from sklearn.cluster import MiniBatchKMeans
from sklearn.decomposition import PCA
from sklearn.model_selection import LeaveOneOut
from sklearn.pipeline import make_pipeline
from sklearn.svm import SVC
from sklearn.utils import check_random_state

import _benchlib as bl
from vplnet import AEVQuantizer, LocalLinearMap, SangerPCA, VPLClassifier, make_classifier
from vplnet.nets import _kernels

N_VQ, N_PCA, N_LLM = 12, 8, 20
SOLVERS = {
    "exact": dict(pca_solver="exact", llm_solver="lstsq"),
    "gha": dict(pca_solver="gha", llm_solver="online"),
}
LOO_GOAL_RATIO = 3.0
GHA_LOO_GOAL_S = 180.0


def vpl(kind, seed):
    return VPLClassifier(N_VQ, N_PCA, N_LLM, random_state=seed, **SOLVERS[kind])


def sk_pipeline(seed):
    return make_pipeline(PCA(50, random_state=seed), SVC())


# -- kernels ----------------------------------------------------------------------


def wta_numpy(Z, C, res_scale, res_norm2, order, lr, wins, dist_sum):
    """Per-sample numpy loop of ``_kernels.wta_pass`` (plain WTA, no conscience)."""
    for s in order:
        z = Z[s]
        diff = C - z
        d = np.einsum("ij,ij->i", diff, diff) + res_scale * res_scale * res_norm2
        k = int(np.argmin(d))
        wins[k] += 1
        dist_sum[k] += d[k]
        C[k] += lr * (z - C[k])
        res_scale[k] *= 1.0 - lr


def gha_numpy(Z, W, order, eta0, t0, tau):
    """Per-sample numpy loop of ``_kernels.gha_pass``: dW = eta (y x^T - LT[y y^T] W)."""
    t = t0
    for s in order:
        x = Z[s]
        eta = eta0 / (1.0 + t / tau)
        y = W @ x
        W += eta * (np.outer(y, x) - np.tril(np.outer(y, y)) @ W)
        t += 1
    return t


def _timed(fn, make_state, repeats):
    """Median seconds of ``fn(*state)`` with a fresh state each time (state set-up untimed)."""
    fn(*make_state())  # warm-up: numba compiles (or loads its cache) on the first call
    times = []
    for _ in range(repeats):
        state = make_state()
        t0 = time.perf_counter()
        fn(*state)
        times.append(time.perf_counter() - t0)
    return times


def section_kernels(X, args):
    rng = np.random.default_rng(args.seed)
    X = X.astype(np.float64)
    n, dim = X.shape
    # span coordinates of the data (what the library runs the kernels on): X = Z B
    U, S, Vt = np.linalg.svd(X, full_matrices=False)
    Zspan = np.ascontiguousarray(U * S)
    Xc = X - X.mean(axis=0)
    U2, S2, _ = np.linalg.svd(Xc, full_matrices=False)
    Zc_span = np.ascontiguousarray(U2 * S2)
    lam1 = S2[0] ** 2 / n
    eta0 = min(0.1 / lam1, 1.0 / float((Xc**2).sum(axis=1).max()))
    tau = 100.0 * n
    order_wta = np.concatenate([rng.permutation(n) for _ in range(2)]).astype(np.int64)
    order_gha = rng.permutation(n).astype(np.int64)
    lo, hi = X.min(axis=0), X.max(axis=0)
    C0 = rng.uniform(lo, hi, size=(N_VQ, dim))
    W0 = rng.standard_normal((N_PCA, dim))
    W0 /= np.linalg.norm(W0, axis=1, keepdims=True)
    empty = np.empty(0)
    reps = max(args.repeats, 3)
    rows, checks = [], []
    for space, Zw, Zg, C_init, W_init in [
        ("full 4779-D", np.ascontiguousarray(X), np.ascontiguousarray(Xc), C0, W0),
        (f"span {Zspan.shape[1]}-D", Zspan, Zc_span, C0 @ Vt.T, W0 @ Vt.T),
    ]:
        def wta_state(C_init=C_init, Zw=Zw):
            C = np.ascontiguousarray(C_init.copy())
            if Zw.shape[1] == dim:
                res = np.zeros(N_VQ)
            else:  # the nodes' out-of-span part: its squared norm enters every distance
                res = np.einsum("ij,ij->i", C0, C0) - np.einsum("ij,ij->i", C, C)
            return (Zw, C, np.ones(N_VQ), np.maximum(res, 0.0), order_wta, 0.1,
                    np.zeros(N_VQ, np.int64), np.zeros(N_VQ))

        def gha_state(W_init=W_init, Zg=Zg):
            return (Zg, np.ascontiguousarray(W_init.copy()), order_gha, eta0, 0, tau)

        # same results?  (kernel vs numpy loop, from the same state)
        a, b = wta_state(), wta_state()
        _kernels.wta_pass(*a, empty)
        wta_numpy(*b)
        checks.append((f"WTA {space}", np.array_equal(a[6], b[6]) and np.allclose(a[1], b[1])))
        a, b = gha_state(), gha_state()
        _kernels.gha_pass(*a)
        gha_numpy(*b)
        checks.append((f"GHA {space}", np.allclose(a[1], b[1], rtol=1e-6, atol=1e-9)))

        for name, kern, gold, state, steps in [
            ("WTA pass (12 nodes, 380 steps)", lambda *s: _kernels.wta_pass(*s, empty),
             wta_numpy, wta_state, len(order_wta)),
            ("GHA pass (8 comps, 190 steps)", _kernels.gha_pass, gha_numpy, gha_state,
             len(order_gha)),
        ]:
            tk, tn = [], []
            for _ in range(reps):  # interleaved
                tk += _timed(kern, state, 1)
                tn += _timed(gold, state, 1)
            mk, mn = bl.median(tk), bl.median(tn)
            rows.append([name, space, bl.fmt_s(mk), bl.fmt_s(mk / steps), bl.fmt_s(mn),
                         bl.fmt_s(mn / steps), f"{mn / mk:.0f}x"])
    # the large-data kernel (feature space, vectorised sums, the data's dtype) on the same
    # 380 steps: its per-step cost against wta_pass's is the cost model of AEVQuantizer
    for dt in (np.float64, np.float32):
        def direct_state(dt=dt):
            return (np.ascontiguousarray(X, dtype=dt), np.ascontiguousarray(C0, dtype=dt),
                    order_wta, 0.1, np.zeros(N_VQ, np.int64), np.zeros(N_VQ))

        def direct(*st):
            _kernels.wta_pass_direct(*st, empty)

        tk = _timed(direct, direct_state, reps)
        mk = bl.median(tk)
        rows.append([f"WTA pass direct, {np.dtype(dt).name}", "full 4779-D", bl.fmt_s(mk),
                     bl.fmt_s(mk / len(order_wta)), "--", "--", "--"])
    print(f"## Compiled kernels vs a per-sample numpy loop (median of {reps})\n")
    bl.table(["pass", "space", "numba", "numba/step", "numpy loop", "numpy/step",
              "numpy / numba"], rows)
    for name, ok in checks:
        print(f"check: {name}: numba kernel == numpy loop: {'yes' if ok else 'NO'}")
    print()


# -- breakdown ----------------------------------------------------------------------


def staged_fit(X, y, kind, seed):
    """Re-run ``VPLClassifier.fit``'s three stages with the public estimators; seconds per stage.

    Seeds are drawn as ``VPLClassifier._fit_vpl`` draws them, so the cells are
    the same as in the whole fit (checked by the caller through ``cell_sizes_``).
    """
    cfg = SOLVERS[kind]
    classes, codes = np.unique(y, return_inverse=True)
    Y = np.zeros((len(y), len(classes)))
    Y[np.arange(len(y)), codes] = 1.0
    Xf = np.asarray(X, dtype=np.float64)
    rs = check_random_state(seed)
    t = {"VQ": 0.0, "PCA": 0.0, "LLM": 0.0}
    t0 = time.perf_counter()
    vq = AEVQuantizer(N_VQ, random_state=rs.randint(2**31)).fit(Xf)
    t["VQ"] = time.perf_counter() - t0
    labels = vq.labels_
    sizes = []
    for c in range(vq.n_nodes_):
        Xc, Yc = Xf[labels == c], Y[labels == c]
        sizes.append(len(Xc))
        q = min(N_PCA, len(Xc) - 1)
        t0 = time.perf_counter()
        P = np.zeros((len(Xc), N_PCA))
        if q > 0:
            pca = SangerPCA(q, solver=cfg["pca_solver"], random_state=rs.randint(2**31)).fit(Xc)
            P[:, :q] = pca.transform(Xc)
        t1 = time.perf_counter()
        LocalLinearMap(N_LLM, solver=cfg["llm_solver"], random_state=rs.randint(2**31)).fit(P, Yc)
        t2 = time.perf_counter()
        t["PCA"] += t1 - t0
        t["LLM"] += t2 - t1
    return t, sorted(sizes)


def section_breakdown(X, y, args):
    print(f"## Time breakdown of one fit (median of {args.repeats})\n")
    rows = []
    for kind in SOLVERS:
        staged_fit(X, y, kind, args.seed)  # warm-up
        stages = {"VQ": [], "PCA": [], "LLM": [], "sum": [], "whole": []}
        same = True
        for r in range(args.repeats):
            seed = args.seed + r
            t, sizes = staged_fit(X, y, kind, seed)
            for k, v in t.items():
                stages[k].append(v)
            stages["sum"].append(sum(t.values()))
            t0 = time.perf_counter()
            clf = vpl(kind, seed).fit(X, y)
            stages["whole"].append(time.perf_counter() - t0)
            same &= sorted(clf.cell_sizes_.tolist()) == sizes
        whole = bl.median(stages["whole"])
        for k in ["VQ", "PCA", "LLM"]:
            m = bl.median(stages[k])
            rows.append([kind, k, bl.fmt_s(m), f"{m / whole:.0%}"])
        rows.append([kind, "sum of stages", bl.fmt_s(bl.median(stages["sum"])),
                     f"{bl.median(stages['sum']) / whole:.0%}"])
        rows.append([kind, "VPLClassifier.fit (whole)", bl.fmt_s(whole), "100%"])
        print(f"check: {kind}: staged cells == VPLClassifier cells in every repeat: "
              f"{'yes' if same else 'NO (library changed its seeding; stages still comparable)'}")
    print()
    bl.table(["solvers", "stage", "median", "share of whole fit"], rows)

    for kind in SOLVERS:
        pr = cProfile.Profile()
        pr.enable()
        vpl(kind, args.seed).fit(X, y)
        pr.disable()
        s = io.StringIO()
        pstats.Stats(pr, stream=s).sort_stats("tottime").print_stats(12)
        body = s.getvalue()
        body = body[body.find("ncalls") - 3:] if "ncalls" in body else body
        total = pstats.Stats(pr).total_tt
        print(f"### cProfile of one {kind} fit ({total:.2f} s under the profiler), by own time\n")
        print("```\n" + body.rstrip() + "\n```\n")


# -- fit / loo --------------------------------------------------------------------------


def _estimators(seed):
    return {
        "PCA(50)+SVC": lambda: sk_pipeline(seed),
        "VPL exact (exact/lstsq)": lambda: vpl("exact", seed),
        "VPL paper (gha/online)": lambda: vpl("gha", seed),
    }


def section_fit(X, y, args):
    ests = _estimators(args.seed)
    for make in ests.values():  # warm-up: numba, BLAS
        make().fit(X, y)
    times = {k: [] for k in ests}
    cpu = {k: [] for k in ests}
    for _ in range(args.repeats):
        for k, make in ests.items():
            est = make()
            c0, t0 = time.process_time(), time.perf_counter()
            est.fit(X, y)
            times[k].append(time.perf_counter() - t0)
            cpu[k].append(time.process_time() - c0)
    base = bl.median(times["PCA(50)+SVC"])
    print(f"## One fit on 190 windows of 4779 px (median of {args.repeats})\n")
    rows = [[k, bl.fmt_s(bl.median(v)), bl.spread(v), bl.fmt_s(bl.median(cpu[k])),
             f"{bl.median(v) / base:.2f}"] for k, v in times.items()]
    bl.table(["estimator", "wall median", "min..max", "CPU median", "x PCA(50)+SVC"], rows)


def section_loo(X, y, args):
    step = 10 if args.quick else 1  # quick: every 10th fold (all objects), 19 in all
    folds = list(LeaveOneOut().split(X))[::step]
    n_folds = len(folds)
    scale = len(X) / n_folds
    ests = _estimators(args.seed)
    names = list(ests)
    for make in ests.values():
        make().fit(X[:-1], y[:-1])  # warm-up
    # Interleaved per fold (the three estimators fit the same fold one after the
    # other, in rotating order), so a burst of load on this shared machine hits
    # all three alike and the ratios stay meaningful; totals are sums over folds.
    totals = {k: [] for k in ests}
    cpu = {k: [] for k in ests}
    fold_med = {k: [] for k in ests}
    acc = {}
    for r in range(args.loo_repeats):
        wall = {k: [] for k in ests}
        proc = {k: 0.0 for k in ests}
        correct = {k: 0 for k in ests}
        for f, (train, test) in enumerate(folds):
            for k in names[f % 3:] + names[: f % 3]:
                est = ests[k]()
                c0, t0 = time.process_time(), time.perf_counter()
                est.fit(X[train], y[train])
                pred = est.predict(X[test])
                wall[k].append(time.perf_counter() - t0)
                proc[k] += time.process_time() - c0
                correct[k] += int(pred[0] == y[test][0])
        for k in names:
            totals[k].append(sum(wall[k]) * scale)
            cpu[k].append(proc[k] * scale)
            fold_med[k].append(bl.median(wall[k]))
            acc[k] = correct[k] / n_folds
        print(f"  repeat {r + 1}/{args.loo_repeats}: " + "; ".join(
            f"{k} {totals[k][-1]:.1f} s" for k in names)
            + (" (extrapolated)" if scale != 1 else "")
            + f"; load average {os.getloadavg()[0]:.2f}", flush=True)
    base = bl.median(totals["PCA(50)+SVC"])
    base_fold = bl.median(fold_med["PCA(50)+SVC"])
    what = f"{n_folds} of 190 folds, x{scale:.0f} extrapolated" if scale != 1 else "190 fits"
    print(f"\n## Leave-one-out over 190 windows ({what}; median of {args.loo_repeats})\n")
    rows = [[k, bl.fmt_s(bl.median(v)), bl.spread(v), bl.fmt_s(bl.median(cpu[k])),
             f"{bl.median(v) / base:.2f}", bl.fmt_s(bl.median(fold_med[k])),
             f"{bl.median(fold_med[k]) / base_fold:.2f}", f"{acc[k]:.3f}"]
            for k, v in totals.items()]
    bl.table(["estimator", "LOO wall (sum)", "min..max", "CPU", "x PCA(50)+SVC",
              "median fold", "x PCA(50)+SVC", "LOO accuracy"], rows)
    ex = bl.median(totals["VPL exact (exact/lstsq)"])
    gha = bl.median(totals["VPL paper (gha/online)"])
    tag = " (quick: extrapolated)" if scale != 1 else ""
    bl.goal(f"exact-solver LOO <= {LOO_GOAL_RATIO:.0f}x PCA(50)+SVC LOO{tag}",
            ex <= LOO_GOAL_RATIO * base,
            f"{ex:.1f} s vs {base:.1f} s = {ex / base:.2f}x")
    bl.goal(f"GHA LOO <= {GHA_LOO_GOAL_S:.0f} s on 2 cores{tag}", gha <= GHA_LOO_GOAL_S,
            f"{gha:.1f} s = {gha / 60:.2f} min")


# -- scaling ----------------------------------------------------------------------------

SCALING_SIZES = "1000,4000,16000,64000,100000"
SCALING_SIZES_QUICK = "1000,4000,16000"
SKLEARN_SIZES = "16000,64000"
SCALING_CONFIGS = {
    "paper": "VPLClassifier(12, 8, 20), raw windows",
    "recommended": 'make_classifier("recommended"), HOG + VPL',
    "sklearn": "MiniBatchKMeans(12) + PCA(8) per cluster",
}
SCALING_CHUNK = 4096  # rows of the data built at a time (float64 temporaries of this size)
SCALING_WARMUP = 256  # windows of the untimed warm-up fit in each child
SCALING_TEST = 4000  # fresh jittered windows on which each fitted VPL is scored
LINEAR_GOAL = 1.5  # time per window at the largest size <= this x at the smallest
SKLEARN_GOAL_SIZES = (16000, 64000)
BIG_N, BIG_GOAL_S = 100_000, 60.0
MEMORY_GOAL = 2.0  # peak RSS <= this x the input matrix at the largest size


def _sizes(text, option):
    try:
        sizes = sorted({int(v.replace("_", "")) for v in text.split(",") if v.strip()})
    except ValueError:
        sys.exit(f"{option}: expected comma-separated window counts, got {text!r}")
    if not sizes or sizes[0] < 1:
        sys.exit(f"{option}: expected positive window counts, got {text!r}")
    return sizes


def _sklearn_fit(X, seed):
    """The scikit-learn pipeline: MiniBatchKMeans(12) on X, then PCA(8) on each cluster's windows.

    Returns the number of clusters that got a PCA (a cluster needs 2 windows; one with
    fewer than 8 gets as many components as windows).
    """
    km = MiniBatchKMeans(N_VQ, random_state=seed).fit(X)
    n = 0
    for c in range(N_VQ):
        Xc = X[km.labels_ == c]
        if len(Xc) >= 2:
            PCA(min(N_PCA, len(Xc)), random_state=seed).fit(Xc)
            n += 1
    return n


def scaling_child(spec):
    """One measurement in this (fresh) process; prints its record as one JSON line."""
    config, n, seed = spec["config"], spec["n"], spec["seed"]
    with bl.blas_threads(spec.get("blas_threads")):
        X_coil, obj, _ = bl.load_coil20_windows()
        X, y = bl.jittered_matrix(X_coil, obj, n, np.random.default_rng(seed),
                                  chunk=SCALING_CHUNK)
        del X_coil
        model = {}
        if config == "paper":
            def fit(Xs, ys):
                model["clf"] = VPLClassifier(N_VQ, N_PCA, N_LLM, random_state=seed).fit(Xs, ys)
                return model["clf"].n_cells_

            def accuracy(Xt, yt):
                return float(np.mean(model["clf"].predict(Xt) == yt))
        elif config == "recommended":
            def fit(Xs, ys):
                clf = make_classifier("recommended", random_state=seed)
                model["clf"] = clf.fit(Xs, {"object": ys.astype(str)})
                return clf.n_cells_

            def accuracy(Xt, yt):
                return float(np.mean(model["clf"].predict(Xt)[:, 1] == yt.astype(str)))
        elif config == "sklearn":
            accuracy = None

            def fit(Xs, ys):
                return _sklearn_fit(Xs, seed)
        else:
            sys.exit(f"unknown scaling configuration {config!r}")
        w = min(n, SCALING_WARMUP)
        fit(X[:w], y[:w])  # untimed: numba's cache (or compilation), BLAS start-up
        gc.collect()
        peak_generation = bl.proc_status_bytes("VmHWM")
        try:  # from here VmHWM is the peak of the fit (with X and the interpreter)
            with open("/proc/self/clear_refs", "w") as fh:
                fh.write("5")
            peak_scope = "fit"
        except OSError:
            peak_scope = "process"
        rss_before = bl.proc_status_bytes("VmRSS")
        c0, t0 = time.process_time(), time.perf_counter()
        n_cells = fit(X, y)
        seconds = time.perf_counter() - t0
        cpu = time.process_time() - c0
        peak = bl.proc_status_bytes("VmHWM")
        held_out = None
        if accuracy is not None:  # fresh jittered windows, not in the training set
            del X
            gc.collect()
            X_coil, obj, _ = bl.load_coil20_windows()
            Xt, yt = bl.jittered_matrix(X_coil, obj, SCALING_TEST, np.random.default_rng(
                seed + 10_000), chunk=SCALING_CHUNK)
            held_out = accuracy(Xt, yt)
    import resource

    print(json.dumps({
        "config": config, "n": n, "seed": seed, "status": "ok", "seconds": seconds,
        "cpu_seconds": cpu, "peak_rss_bytes": peak, "peak_scope": peak_scope,
        "rss_before_fit_bytes": rss_before, "peak_rss_generation_bytes": peak_generation,
        "ru_maxrss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
        "input_bytes": int(n * bl.N_PIXELS * 4), "input_dtype": "float32",
        "n_cells": int(n_cells), "held_out_accuracy": held_out,
    }))


def _run_child(spec, timeout):
    cmd = [sys.executable, os.path.abspath(__file__), "--_child", json.dumps(spec)]
    t0 = time.perf_counter()
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:  # subprocess.run has killed the child
        return {**spec, "status": "timeout", "detail": f"killed after {timeout:.0f} s"}
    wall = time.perf_counter() - t0
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
    if out.returncode != 0 or not lines:
        tail = (out.stderr.strip().splitlines() or ["(no output)"])[-1][:200]
        why = (f"killed by signal {-out.returncode}" if out.returncode < 0
               else f"exit {out.returncode}")
        return {**spec, "status": "failed", "detail": f"{why}: {tail}", "child_wall_s": wall}
    return {**json.loads(lines[-1]), "child_wall_s": wall}


def _scaling_record_file(args, rows, goals=None):
    if not args.json:
        return
    bl.write_json_atomic(args.json, {
        "benchmark": "bench_training.py scaling",
        "command": " ".join([os.path.relpath(sys.argv[0])] + sys.argv[1:]),
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": {"cores": os.cpu_count(), "cpu": bl.cpu_model()},
        "code": bl.git_revision(), "blas": bl.blas_info(),
        "configs": SCALING_CONFIGS, "seed": args.seed, "repeats": args.scaling_repeats,
        "child_timeout_s": args.child_timeout, "rows": rows, "goals": goals,
    })


def section_scaling(args):
    sizes = _sizes(args.sizes or (SCALING_SIZES_QUICK if args.quick else SCALING_SIZES),
                   "--sizes")
    sk_asked = _sizes(args.sklearn_sizes, "--sklearn-sizes")
    sk_sizes = [n for n in sk_asked if n in sizes]
    configs = list(SCALING_CONFIGS)
    print(f"## Scaling: one fit on n jittered COIL-20 windows of {bl.N_PIXELS} px, float32 "
          f"(each in a fresh process; median of {args.scaling_repeats})\n")
    dropped = [n for n in sk_asked if n not in sizes]
    print(f"sizes {', '.join(f'{n:,}' for n in sizes)}; scikit-learn pipeline at "
          f"{', '.join(f'{n:,}' for n in sk_sizes) or 'none'}"
          + (f" (not in --sizes, skipped: {', '.join(f'{n:,}' for n in dropped)})"
             if dropped else "")
          + f"; child timeout {args.child_timeout:.0f} s")
    for k, v in SCALING_CONFIGS.items():
        print(f"  {k}: {v}")
    print(flush=True)
    rows = []
    for n in sizes:
        for r in range(args.scaling_repeats):
            for config in configs:
                if config == "sklearn" and n not in sk_sizes:
                    continue
                spec = {"config": config, "n": n, "seed": args.seed, "repeat": r,
                        "blas_threads": args.blas_threads}
                rec = _run_child(spec, args.child_timeout)
                rec["repeat"] = r
                rows.append(rec)
                _scaling_record_file(args, rows)
                if rec["status"] == "ok":
                    msg = (f"{rec['seconds']:.2f} s ({1e3 * rec['seconds'] / n:.2f} ms/window, "
                           f"CPU/wall {rec['cpu_seconds'] / rec['seconds']:.2f}), peak RSS "
                           f"{rec['peak_rss_bytes'] / 1e9:.2f} GB = "
                           f"{rec['peak_rss_bytes'] / rec['input_bytes']:.2f} x input, "
                           f"{rec['n_cells']} cells")
                else:
                    msg = f"{rec['status'].upper()}: {rec['detail']}"
                print(f"  {n:,} windows, {config}, repeat {r + 1}/{args.scaling_repeats}: {msg}; "
                      f"load average {os.getloadavg()[0]:.2f}", flush=True)

    def stat(n, config, key="seconds"):
        """Median of ``key`` over the repeats; None when not measured, inf when one failed."""
        recs = [x for x in rows if x["n"] == n and x["config"] == config]
        if not recs:
            return None
        if any(x["status"] != "ok" for x in recs):
            return float("inf")
        return bl.median([x[key] for x in recs])

    def status(n, config):
        bad = [x for x in rows if x["n"] == n and x["config"] == config and x["status"] != "ok"]
        return f"{bad[0]['status']} ({bad[0]['detail']})" if bad else "ok"

    def cell(n, config, key, fmt):
        """A table cell: the median formatted, "--" when not measured, else the failure."""
        v = stat(n, config, key)
        if v is None:
            return "--"
        if v == float("inf"):
            return next(x["status"] for x in rows
                        if x["n"] == n and x["config"] == config and x["status"] != "ok")
        return fmt(v)

    input_bytes = {n: n * bl.N_PIXELS * 4 for n in sizes}
    table = []
    for n in sizes:
        t, sk = stat(n, "paper"), stat(n, "sklearn")
        cpu = stat(n, "paper", "cpu_seconds")
        ok = t is not None and t != float("inf")
        table.append([
            f"{n:,}", cell(n, "paper", "seconds", lambda v: f"{v:.2f}"),
            cell(n, "paper", "seconds", lambda v, n=n: f"{1e3 * v / n:.2f}"),
            cell(n, "paper", "peak_rss_bytes", lambda v: f"{v / 1e9:.2f}"),
            cell(n, "paper", "peak_rss_bytes", lambda v, n=n: f"{v / input_bytes[n]:.2f}"),
            cell(n, "recommended", "seconds", lambda v: f"{v:.2f}"),
            cell(n, "sklearn", "seconds", lambda v: f"{v:.2f}"),
            f"{t / sk:.2f}" if ok and sk not in (None, float("inf")) else "--",
            f"{cpu / t:.2f}" if ok else "--",
            cell(n, "paper", "held_out_accuracy", lambda v: f"{v:.1%}"),
            cell(n, "recommended", "held_out_accuracy", lambda v: f"{v:.1%}"),
        ])
    print(f"\n## Fit time and memory against the number of windows ({os.cpu_count()} cores; "
          f"median of {args.scaling_repeats})\n")
    bl.table(["windows", "VPL paper fit s", "ms/window", "peak RSS GB", "peak/input",
              "recommended fit s", "sklearn MBKMeans+PCA s", "VPL/sklearn ratio",
              "VPL CPU/wall", "paper held-out", "recommended held-out"], table)
    print(f"peak RSS: the child's resident peak during the paper VPL's fit (X, the interpreter "
          f"and the nets; VmHWM after a reset), against the float32 input matrix "
          f"(n x {bl.N_PIXELS} x 4 bytes).  CPU/wall: process CPU seconds over wall seconds "
          f"of that fit (1 = one core).  held-out: accuracy (COIL object) on {SCALING_TEST:,} "
          f"fresh jittered windows.\n")

    goals = []

    def goal(name, ok, detail):
        goals.append({"goal": name, "pass": bool(ok), "detail": detail})
        bl.goal(name, ok, detail)

    def skip(name, why):
        goals.append({"goal": name, "pass": None, "detail": why})
        bl.goal_skipped(name, why)

    small, large = sizes[0], sizes[-1]
    t_small, t_large = stat(small, "paper"), stat(large, "paper")
    name = (f"time per window at {large:,} <= {LINEAR_GOAL} x at {small:,} "
            "(issue: 1,000 -> 100,000)")
    if small == large:
        skip(name, "one size only")
    elif float("inf") in (t_small, t_large):
        goal(name, False,
             f"{small:,}: {status(small, 'paper')}; {large:,}: {status(large, 'paper')}")
    else:
        a, b = 1e3 * t_small / small, 1e3 * t_large / large
        goal(name, b <= LINEAR_GOAL * a, f"{b:.2f} vs {a:.2f} ms/window = {b / a:.2f}x")
    for n in sorted(set(sk_sizes) | set(SKLEARN_GOAL_SIZES)):
        name = f"VPL paper fit <= MiniBatchKMeans+PCA fit at {n:,} windows" + (
            "" if n in SKLEARN_GOAL_SIZES else " (not one of the issue's sizes)")
        t, sk = stat(n, "paper"), stat(n, "sklearn")
        if t is None or sk is None:
            skip(name, "not measured in this run")
        elif float("inf") in (t, sk):
            goal(name, False, f"VPL: {status(n, 'paper')}; sklearn: {status(n, 'sklearn')}")
        else:
            goal(name, t <= sk, f"{t:.2f} s vs {sk:.2f} s = {t / sk:.2f}x")
    name = f"{BIG_N:,} windows fit <= {BIG_GOAL_S:.0f} s ({os.cpu_count()} cores here)"
    t = stat(BIG_N, "paper")
    if t is None:
        skip(name, f"not measured in this run (largest size {large:,})")
    elif t == float("inf"):
        goal(name, False, status(BIG_N, "paper"))
    else:
        goal(name, t <= BIG_GOAL_S, f"{t:.1f} s = {1e3 * t / BIG_N:.2f} ms/window")
    name = f"peak RSS <= {MEMORY_GOAL:.0f} x the input matrix at the largest size ({large:,})"
    peak = stat(large, "paper", "peak_rss_bytes")
    if peak is None:
        skip(name, "not measured")
    elif peak == float("inf"):
        goal(name, False, status(large, "paper"))
    else:
        goal(name, peak <= MEMORY_GOAL * input_bytes[large],
             f"{peak / 1e9:.2f} GB vs {input_bytes[large] / 1e9:.2f} GB = "
             f"{peak / input_bytes[large]:.2f}x")
    _scaling_record_file(args, rows, goals)
    if args.json:
        print(f"\nwrote {len(rows)} measurements to {args.json}")


def section_threads(X, y, args):
    import vplnet._presets as presets
    import vplnet.nets._vpl as vpl_module
    from threadpoolctl import threadpool_limits

    X_all, obj, _ = bl.load_coil20_windows()
    rng = np.random.default_rng(args.seed)
    sizes = [int(v) for v in args.thread_sizes.split(",") if v.strip()]
    big = max(sizes) if sizes else 0
    Xj, yj = bl.jittered_matrix(X_all, obj, big, rng) if big else (None, None)
    sets = [("190 (paper scale)", X, y)] + [(f"{n:,}", Xj[:n], yj[:n]) for n in sizes]
    configs = {"paper": lambda: VPLClassifier(N_VQ, N_PCA, N_LLM, random_state=args.seed),
               "recommended": lambda: VPLClassifier(**presets.preset_params("recommended"),
                                                    random_state=args.seed)}
    real = vpl_module.threadpool_limits

    def two_threads(limits=None, user_api=None):
        return threadpool_limits(limits=2, user_api="blas")

    rows = []
    for label, Xs, ys in sets:
        for name, make in configs.items():
            make().fit(Xs[:256], ys[:256])  # warm-up
            times = {1: [], 2: []}
            for _ in range(args.repeats):
                for n_threads in (1, 2):
                    vpl_module.threadpool_limits = real if n_threads == 1 else two_threads
                    try:
                        t0 = time.perf_counter()
                        make().fit(Xs, ys)
                        times[n_threads].append(time.perf_counter() - t0)
                    finally:
                        vpl_module.threadpool_limits = real
            one, two = bl.median(times[1]), bl.median(times[2])
            rows.append([label, name, bl.fmt_s(one), bl.fmt_s(two), f"{two / one:.2f}"])
            print(f"  {label} {name}: 1 thread {bl.fmt_s(one)}, 2 threads {bl.fmt_s(two)}",
                  flush=True)
    bl.table(["windows", "configuration", "1 BLAS thread", "2 BLAS threads", "2 / 1"], rows)


def main():
    p = bl.parser(__doc__.splitlines()[0], default_repeats=7)
    p.add_argument("--loo-repeats", type=int, default=None,
                   help="repeats of each whole leave-one-out (default 3, 1 with --quick)")
    p.add_argument("--sections", default="kernels,breakdown,fit,loo",
                   help="comma-separated subset of kernels,breakdown,fit,loo,scaling, or all "
                        "(default: kernels,breakdown,fit,loo; scaling is opt-in)")
    p.add_argument("--sizes", default=None,
                   help=f"scaling: window counts (default {SCALING_SIZES}; "
                        f"{SCALING_SIZES_QUICK} with --quick)")
    p.add_argument("--sklearn-sizes", default=SKLEARN_SIZES,
                   help="scaling: the sizes (of --sizes) at which the scikit-learn "
                        f"MiniBatchKMeans + PCA pipeline is timed too (default {SKLEARN_SIZES})")
    p.add_argument("--scaling-repeats", type=int, default=1,
                   help="scaling: measurements per size and configuration (default 1)")
    p.add_argument("--child-timeout", type=float, default=900.0,
                   help="scaling: seconds after which a measurement's process is killed "
                        "(default 900)")
    p.add_argument("--json", default=None, metavar="PATH",
                   help="scaling: write every measurement to PATH as JSON (atomically)")
    p.add_argument("--thread-sizes", default="4000,16000",
                   help="threads: jittered window counts besides the 190 (default 4000,16000)")
    p.add_argument("--_child", default=None, help=argparse.SUPPRESS)
    args = bl.finish_args(p.parse_args(), default_repeats=7)
    if args._child is not None:
        scaling_child(json.loads(args._child))
        return
    if args.loo_repeats is None:
        args.loo_repeats = 1 if args.quick else 3
    if args.scaling_repeats < 1:
        p.error("--scaling-repeats must be >= 1")
    if args.child_timeout <= 0:
        p.error("--child-timeout must be > 0")
    known = ["kernels", "breakdown", "fit", "loo", "scaling", "threads"]
    sections = [s.strip() for s in args.sections.split(",") if s.strip()]
    if sections == ["all"]:
        sections = known
    unknown = set(sections) - set(known)
    if unknown:
        p.error(f"unknown sections {sorted(unknown)}")
    bl.print_header("VPL training benchmark", args)
    print(f"loo repeats: {args.loo_repeats}; sections: {', '.join(sections)}\n")
    X = y = None
    if set(sections) - {"scaling"}:  # threads uses the 190 windows too
        X_all, obj, pose = bl.load_coil20_windows()
        X, y = bl.paper_scale_set(X_all, obj, pose)
        print(f"data: {X.shape[0]} windows of {X.shape[1]} px, COIL-20 objects 1-10 x poses "
              f"{bl.PAPER_POSES.tolist()}, {X.dtype}\n")
    t_start = time.perf_counter()
    with bl.blas_threads(args.blas_threads):
        if args.blas_threads is not None:
            print(f"BLAS limited to {args.blas_threads} threads: {bl.blas_info()}\n")
        for s in sections:
            t0 = time.perf_counter()
            {"kernels": lambda: section_kernels(X, args),
             "breakdown": lambda: section_breakdown(X, y, args),
             "fit": lambda: section_fit(X, y, args),
             "loo": lambda: section_loo(X, y, args),
             "scaling": lambda: section_scaling(args),
             "threads": lambda: section_threads(X, y, args)}[s]()
            print(f"(section {s}: {time.perf_counter() - t0:.0f} s)\n")
    bl.print_footer(t_start)


if __name__ == "__main__":
    main()
