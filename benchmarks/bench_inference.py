"""Inference speed of VPLClassifier(12, 8, 20) on 81 x 59 float32 windows, raw and on HOG.

Figures (medians over ``--repeats``, all in the same run):

* batch throughput of ``predict`` on 10,000 windows, in windows per second;
* the roofline: one ``X @ W`` with ``W`` of n_vq + n_pca = 20 float32 columns
  (the paper's "N_VQ + N_PCA filter operations per classification" as one
  matrix product, OpenBLAS) -- goal (issue 14): VPL at least 0.8 x of it back to
  back; the earlier goal: half of it with every call interleaved with the roofline's;
* a scikit-learn ``PCA(50) + SVC`` pipeline's ``predict`` on the same batch;
* the descriptor stage: ``VPLClassifier(12, 8, 20, descriptor=HOG())`` (9
  orientations, 8 x 8 cells, 2 x 2 blocks: 1944 features) against its roofline,
  the HOG alone plus ``F @ W_F`` on its features (``W_F`` of 20 columns), and
  against ``HOG + SVC(kernel="rbf", gamma="scale")`` fitted on the same 190
  training windows -- goal: HOG + VPL >= 5 x HOG + RBF-SVM;
* single-window latency: median of many ``predict(x[None])`` calls.

"Back to back" runs each thing's calls in a row, as a user's loop over batches does,
in blocks that take turns (``--rounds``), after a warm-up of at least 0.2 s (so the
threads of the previous thing's pool -- OpenBLAS's spin about 0.1 s after a product --
are idle); the ratio is the median over rounds of each round's ratio of block medians.
"Interleaved" alternates single calls of roofline, VPL and pipeline.

Training data: the 190 paper-scale COIL-20 windows (objects 1-10 x 19 poses);
the 10,000-window batch is resampled from all 72 poses of those 10 objects,
jittered (shift +-2 px, gain, offset, noise).  ``--profile`` adds a cProfile
of one batch ``predict``; ``--no-hog`` leaves out the descriptor rows.

    python benchmarks/bench_inference.py [--quick] [--repeats N] [--rounds N] [--profile]
                                         [--no-hog] [--blas-threads N]
"""

from __future__ import annotations

import cProfile
import pstats
import time

import numpy as np
from sklearn.decomposition import PCA
from sklearn.pipeline import make_pipeline
from sklearn.svm import SVC

import _benchlib as bl
from vplnet import VPLClassifier
from vplnet._presets import preset_params
from vplnet.features import HOG

N_VQ, N_PCA, N_LLM = 12, 8, 20
WARM_S = 0.2  # warm-up of a back-to-back block: the previous pool's threads go idle


def main():
    p = bl.parser(__doc__.splitlines()[0], default_repeats=15)
    p.add_argument("--batch", type=int, default=None, help="batch size (default 10000)")
    p.add_argument("--calls", type=int, default=None,
                   help="single-window predict calls for the latency (default 2000)")
    p.add_argument("--rounds", type=int, default=None,
                   help="rounds of back-to-back blocks (default 5, 1 with --quick)")
    p.add_argument("--profile", action="store_true", help="cProfile one batch predict")
    p.add_argument("--no-hog", action="store_true", help="leave out the HOG descriptor rows")
    args = bl.finish_args(p.parse_args(), default_repeats=15)
    batch = args.batch or (2000 if args.quick else 10_000)
    calls = args.calls or (200 if args.quick else 2000)
    args.rounds = args.rounds or (1 if args.quick else 5)
    t_start = time.perf_counter()
    bl.print_header("VPL inference benchmark", args)
    with bl.blas_threads(args.blas_threads):
        if args.blas_threads is not None:
            print(f"BLAS limited to {args.blas_threads} threads: {bl.blas_info()}\n")
        run(args, batch, calls)
    bl.print_footer(t_start)


def back_to_back(fns, repeats, rounds, short=()):
    """Each function's calls in a row, in blocks that take turns over ``rounds`` rounds
    (rotating the order); ``short`` (slow) ones get a fifth of the repeats.  Returns
    ``{name: [block median of each round]}``."""
    names = list(fns)
    out = {k: [] for k in names}
    for r in range(rounds):
        for k in names[r % len(names):] + names[:r % len(names)]:
            fn = fns[k]
            t0 = time.perf_counter()
            fn()
            while time.perf_counter() - t0 < WARM_S:
                fn()
            n = max(1, repeats // 5) if k in short else repeats
            out[k].append(bl.median(bl.time_repeats(fn, n, warmup=0)))
    return out


def ratio_rounds(num, den):
    """Median over rounds of ``num[r] / den[r]``."""
    return bl.median([a / b for a, b in zip(num, den)])


def ratio_minima(num, den):
    """``min(num) / min(den)``: the quietest round of each (the machine is shared)."""
    return min(num) / min(den)


def run(args, batch, calls):
    rng = np.random.default_rng(args.seed)
    X_all, obj, pose = bl.load_coil20_windows()
    X_train, y_train = bl.paper_scale_set(X_all, obj, pose)
    pool = np.isin(obj, bl.PAPER_OBJECTS)
    Xb, yb = bl.jittered_batch(X_all[pool], obj[pool], batch, rng)
    print(f"train: {X_train.shape[0]} windows of {X_train.shape[1]} px (COIL-20 objects 1-10 x "
          f"19 poses); batch: {Xb.shape[0]} x {Xb.shape[1]} {Xb.dtype} "
          f"({Xb.nbytes / 2**20:.0f} MiB), jittered from all 72 poses of those objects\n")

    vpl = VPLClassifier(N_VQ, N_PCA, N_LLM, random_state=args.seed).fit(X_train, y_train)
    pipe = make_pipeline(PCA(50, random_state=args.seed), SVC()).fit(X_train, y_train)
    W = np.ascontiguousarray(rng.standard_normal((Xb.shape[1], N_VQ + N_PCA)), dtype=np.float32)
    print(f"VPL: {vpl.n_cells_} cells, sizes {sorted(vpl.cell_sizes_.tolist())}; batch accuracy "
          f"VPL {np.mean(vpl.predict(Xb) == yb):.3f}, PCA(50)+SVC "
          f"{np.mean(pipe.predict(Xb) == yb):.3f} (sanity only)\n")

    # -- interleaved: all three take turns call by call, so load changes hit them alike
    roof_name, vpl_name, pipe_name = ("roofline X @ W (20 cols)", "VPLClassifier.predict",
                                      "PCA(50)+SVC predict")
    fns = {roof_name: lambda: Xb @ W, vpl_name: lambda: vpl.predict(Xb),
           pipe_name: lambda: pipe.predict(Xb)}
    for fn in fns.values():  # warm-up (numba, BLAS buffers, page faults)
        fn()
    times = {k: [] for k in fns}
    for _ in range(args.repeats):
        for k, fn in fns.items():
            times[k] += bl.time_repeats(fn, 1, warmup=0)
    med = {k: bl.median(v) for k, v in times.items()}
    roof = med[roof_name]
    # paired ratio: each repeat's roofline against the call right after it, then the
    # median -- robust to the load of this shared machine changing between repeats
    paired = {k: bl.median([r / t for r, t in zip(times[roof_name], v)]) for k, v in times.items()}
    rows = []
    for k, v in times.items():
        rows.append([k, bl.fmt_s(med[k]), bl.spread(v), f"{batch / med[k]:,.0f}",
                     f"{paired[k]:.3f}", f"{roof / med[k]:.3f}", f"{min(times[roof_name]) / min(v):.3f}",
                     f"{Xb.nbytes / med[k] / 1e9:.1f}"])
    print(f"## Batch of {batch} windows, interleaved call by call (median of {args.repeats})\n")
    bl.table(["what", "median", "min..max", "windows/s", "x roofline (paired)",
              "x roofline (medians)", "x roofline (minima)", "GB/s of X"], rows)

    # -- back to back, the goal: blocks of calls in a row, taking turns
    b2b = back_to_back(fns, args.repeats, args.rounds, short={pipe_name})
    bm = {k: bl.median(v) for k, v in b2b.items()}
    print(f"## Batch of {batch} windows, each run back to back ({args.rounds} round(s) of "
          f"blocks of {args.repeats} calls, median of the block medians)\n")
    bl.table(["what", "median", "windows/s", "quietest round", "windows/s (quietest)",
              "x roofline (per round)", "x roofline (quietest)", "rounds (ms)"],
             [[k, bl.fmt_s(bm[k]), f"{batch / bm[k]:,.0f}", bl.fmt_s(min(v)),
               f"{batch / min(v):,.0f}", f"{ratio_rounds(b2b[roof_name], v):.3f}",
               f"{ratio_minima(b2b[roof_name], v):.3f}",
               " ".join(f"{1e3 * t:.1f}" for t in v)] for k, v in b2b.items()])

    # -- the descriptor stage: HOG + VPL against HOG + F @ W_F and HOG + RBF-SVM
    hog_rows = None
    if not args.no_hog:
        hog_rows = run_hog(args, Xb, yb, X_train, y_train, batch, rng)

    # -- single-window latency
    singles = [np.ascontiguousarray(Xb[i : i + 1]) for i in range(min(calls, batch))]
    lat = {}
    single_fns = [(vpl_name, vpl.predict), (pipe_name, pipe.predict),
                  ("roofline x @ W", lambda x: x @ W)]
    if hog_rows is not None:
        single_fns[1:1] = [("HOG + VPL predict", hog_rows["vplh"].predict),
                           ("HOG + RBF-SVM predict", hog_rows["svch"].predict)]
    for name, f in single_fns:
        for x in singles[:20]:
            f(x)
        ts = []
        for x in singles:
            t0 = time.perf_counter()
            f(x)
            ts.append(time.perf_counter() - t0)
        lat[name] = ts
    print(f"## Single-window latency (median of {len(singles)} predict(x[None]) calls)\n")
    rows = [[k, bl.fmt_s(bl.median(v)), bl.fmt_s(float(np.percentile(v, 90))),
             f"{bl.median(v) / bl.median(lat[vpl_name]):.2f}"]
            for k, v in lat.items()]
    bl.table(["what", "median", "p90", "x VPL"], rows)

    ratio_b2b = ratio_rounds(b2b[roof_name], b2b[vpl_name])
    bl.goal("VPL batch throughput >= 0.8 x roofline (back to back; issue 14)", ratio_b2b >= 0.8,
            f"{ratio_b2b:.3f} x roofline (median of {args.rounds} rounds' ratios); quietest "
            f"rounds {batch / min(b2b[vpl_name]):,.0f} against {batch / min(b2b[roof_name]):,.0f} "
            f"windows/s = {ratio_minima(b2b[roof_name], b2b[vpl_name]):.3f} x")
    ratio = paired[vpl_name]
    bl.goal("VPL batch throughput >= 0.5 x roofline (interleaved, paired ratio)", ratio >= 0.5,
            f"{batch / med[vpl_name]:,.0f} windows/s; {ratio:.3f} x roofline "
            f"(roofline {batch / roof:,.0f} windows/s)")
    if hog_rows is not None:
        bl.goal("HOG + VPL in the recommended configuration >= 5 x HOG + RBF-SVM",
                hog_rows["rec_speedup"] >= 5,
                f"{hog_rows['rec_speedup']:.1f} x: {hog_rows['rec_rate']:,.0f} against "
                f"{hog_rows['svc_rate']:,.0f} windows/s")
        s = hog_rows["speedup"]
        bl.goal("HOG + VPL batch throughput >= 5 x HOG + RBF-SVM (back to back)", s >= 5,
                f"{s:.1f} x (median of the rounds' ratios); quietest rounds "
                f"{hog_rows['vpl_rate']:,.0f} against {hog_rows['svc_rate']:,.0f} windows/s")
        print(f"info: HOG + VPL is {hog_rows['roof_ratio']:.3f} x its roofline (quietest rounds: "
              f"{hog_rows['vpl_rate']:,.0f} against HOG alone + F @ W_F "
              f"{hog_rows['roof_rate']:,.0f} windows/s; HOG alone {hog_rows['hog_rate']:,.0f})")
    print(f"info: VPL is {ratio_rounds(b2b[pipe_name], b2b[vpl_name]):.1f}x the "
          f"throughput of PCA(50)+SVC (back to back); single-window VPL latency "
          f"{bl.fmt_s(bl.median(lat[vpl_name]))}")

    if args.profile:
        print(f"\n## cProfile of one VPLClassifier.predict on {batch} windows\n")
        pr = cProfile.Profile()
        pr.enable()
        vpl.predict(Xb)
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(15)


def run_hog(args, Xb, yb, X_train, y_train, batch, rng):
    """The HOG rows: back to back, HOG alone, F @ W_F, HOG + VPL, HOG + RBF-SVM."""
    vplh = VPLClassifier(N_VQ, N_PCA, N_LLM, descriptor=HOG(),
                         random_state=args.seed).fit(X_train, y_train)
    svch = make_pipeline(HOG(), SVC(kernel="rbf", gamma="scale")).fit(X_train, y_train)
    # the recommended configuration (vplnet.PRESETS): soft cells cost N_VQ (N_PCA + 1) products
    rec = {k: v for k, v in preset_params("recommended").items() if k != "descriptor"}
    vplr = VPLClassifier(**rec, descriptor=HOG(power=0.5),
                         random_state=args.seed).fit(X_train, y_train)
    hog = vplh.descriptor_
    F = hog.transform(Xb)
    WF = np.ascontiguousarray(rng.standard_normal((F.shape[1], N_VQ + N_PCA)), dtype=np.float32)
    print(f"HOG: {F.shape[1]} features per window (9 orientations, 8 x 8 cells, 2 x 2 blocks); "
          f"batch accuracy HOG + VPL {np.mean(vplh.predict(Xb) == yb):.3f}, HOG + RBF-SVM "
          f"{np.mean(svch.predict(Xb) == yb):.3f} (sanity only)\n")
    names = ("HOG alone (transform)", "F @ W_F on its features (20 cols)", "HOG + VPL predict",
             "HOG + RBF-SVM predict", "HOG + VPL, recommended (soft cells, N_PCA 32)")
    fns = dict(zip(names, (lambda: hog.transform(Xb), lambda: F @ WF,
                           lambda: vplh.predict(Xb), lambda: svch.predict(Xb),
                           lambda: vplr.predict(Xb))))
    t = back_to_back(fns, args.repeats, args.rounds, short={names[3]})
    hog_t, fw_t, vpl_t, svc_t, rec_t = (t[k] for k in names)
    roof_t = [a + b for a, b in zip(hog_t, fw_t)]
    m = {k: bl.median(v) for k, v in t.items()}
    m_roof = bl.median(roof_t)
    print(f"## HOG + VPL, batch of {batch} windows, each run back to back ({args.rounds} "
          f"round(s); roofline = HOG alone + F @ W_F)\n")
    rows = [[k, bl.fmt_s(m[k]), f"{batch / min(v):,.0f}", f"{ratio_rounds(roof_t, v):.3f}",
             f"{ratio_minima(roof_t, v):.3f}", f"{ratio_rounds(v, vpl_t):.2f}"]
            for k, v in t.items()]
    rows.insert(2, ["roofline: HOG + F @ W_F", bl.fmt_s(m_roof), f"{batch / min(roof_t):,.0f}",
                    "1.000", "1.000", f"{ratio_rounds(roof_t, vpl_t):.2f}"])
    bl.table(["what", "median", "windows/s (quietest)", "x roofline (per round)",
              "x roofline (quietest)", "x HOG + VPL's time (per round)"], rows)
    return {"vplh": vplh, "svch": svch, "speedup": ratio_rounds(svc_t, vpl_t),
            "rec_speedup": ratio_rounds(svc_t, rec_t), "rec_rate": batch / min(rec_t),
            "vpl_rate": batch / min(vpl_t), "svc_rate": batch / min(svc_t),
            "roof_ratio": ratio_rounds(roof_t, vpl_t), "roof_rate": batch / min(roof_t),
            "hog_rate": batch / min(hog_t)}


if __name__ == "__main__":
    main()
