"""Inference speed of VPLClassifier(12, 8, 20) on 81 x 59 float32 windows.

Figures (medians over ``--repeats``, all in the same run):

* batch throughput of ``predict`` on 10,000 windows, in windows per second;
* the roofline: one ``X @ W`` with ``W`` of n_vq + n_pca = 20 float32 columns
  (the paper's "N_VQ + N_PCA filter operations per classification" as one
  matrix product) -- goal: VPL at least half of it;
* a scikit-learn ``PCA(50) + SVC`` pipeline's ``predict`` on the same batch;
* single-window latency: median of many ``predict(x[None])`` calls.

Training data: the 190 paper-scale COIL-20 windows (objects 1-10 x 19 poses);
the 10,000-window batch is resampled from all 72 poses of those 10 objects,
jittered (shift +-2 px, gain, offset, noise).  ``--profile`` adds a cProfile
of one batch ``predict``.

    python benchmarks/bench_inference.py [--quick] [--repeats N] [--profile]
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

N_VQ, N_PCA, N_LLM = 12, 8, 20


def main():
    p = bl.parser(__doc__.splitlines()[0], default_repeats=15)
    p.add_argument("--batch", type=int, default=None, help="batch size (default 10000)")
    p.add_argument("--calls", type=int, default=None,
                   help="single-window predict calls for the latency (default 2000)")
    p.add_argument("--profile", action="store_true", help="cProfile one batch predict")
    args = bl.finish_args(p.parse_args(), default_repeats=15)
    batch = args.batch or (2000 if args.quick else 10_000)
    calls = args.calls or (200 if args.quick else 2000)
    t_start = time.perf_counter()
    bl.print_header("VPL inference benchmark", args)
    with bl.blas_threads(args.blas_threads):
        if args.blas_threads is not None:
            print(f"BLAS limited to {args.blas_threads} threads: {bl.blas_info()}\n")
        run(args, batch, calls)
    bl.print_footer(t_start)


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

    # all three interleaved per repeat, so load changes hit them alike
    fns = {
        "roofline X @ W (20 cols)": lambda: Xb @ W,
        "VPLClassifier.predict": lambda: vpl.predict(Xb),
        "PCA(50)+SVC predict": lambda: pipe.predict(Xb),
    }
    for fn in fns.values():  # warm-up (numba, BLAS buffers, page faults)
        fn()
    times = {k: [] for k in fns}
    for _ in range(args.repeats):
        for k, fn in fns.items():
            times[k] += bl.time_repeats(fn, 1, warmup=0)
    med = {k: bl.median(v) for k, v in times.items()}
    roof_name = "roofline X @ W (20 cols)"
    roof = med[roof_name]
    # paired ratio: each repeat's roofline against the call right after it, then the
    # median -- robust to the load of this shared machine changing between repeats
    paired = {k: bl.median([r / t for r, t in zip(times[roof_name], v)]) for k, v in times.items()}
    rows = []
    for k, v in times.items():
        rows.append([k, bl.fmt_s(med[k]), bl.spread(v), f"{batch / med[k]:,.0f}",
                     f"{paired[k]:.3f}", f"{roof / med[k]:.3f}", f"{min(times[roof_name]) / min(v):.3f}",
                     f"{Xb.nbytes / med[k] / 1e9:.1f}"])
    print(f"## Batch of {batch} windows (median of {args.repeats})\n")
    bl.table(["what", "median", "min..max", "windows/s", "x roofline (paired)",
              "x roofline (medians)", "x roofline (minima)", "GB/s of X"], rows)

    # back to back: each one's calls in a row, as a user's loop over batches runs them.
    # Interleaving puts OpenBLAS's threads, which spin for a while after X @ W, and the
    # compiled kernel's parallel threads on the same two cores.
    b2b = {}
    for k, fn in fns.items():
        fn()
        fn()
        b2b[k] = bl.median(bl.time_repeats(fn, args.repeats, warmup=0))
    print(f"## Batch of {batch} windows, each run back to back (median of {args.repeats})\n")
    bl.table(["what", "median", "windows/s", "x roofline"],
             [[k, bl.fmt_s(v), f"{batch / v:,.0f}", f"{b2b[roof_name] / v:.3f}"]
              for k, v in b2b.items()])

    # single-window latency
    singles = [np.ascontiguousarray(Xb[i : i + 1]) for i in range(min(calls, batch))]
    lat = {}
    for name, f in [("VPLClassifier.predict", vpl.predict), ("PCA(50)+SVC predict", pipe.predict),
                    ("roofline x @ W", lambda x: x @ W)]:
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
             f"{bl.median(v) / bl.median(lat['VPLClassifier.predict']):.2f}"]
            for k, v in lat.items()]
    bl.table(["what", "median", "p90", "x VPL"], rows)

    ratio = paired["VPLClassifier.predict"]
    bl.goal("VPL batch throughput >= 0.5 x roofline (interleaved, paired ratio)", ratio >= 0.5,
            f"{batch / med['VPLClassifier.predict']:,.0f} windows/s; {ratio:.3f} x roofline "
            f"(roofline {batch / roof:,.0f} windows/s)")
    ratio_b2b = b2b[roof_name] / b2b["VPLClassifier.predict"]
    bl.goal("VPL batch throughput >= 0.5 x roofline (back to back)", ratio_b2b >= 0.5,
            f"{batch / b2b['VPLClassifier.predict']:,.0f} windows/s; {ratio_b2b:.3f} x roofline "
            f"(roofline {batch / b2b[roof_name]:,.0f} windows/s)")
    print(f"info: VPL is {med['PCA(50)+SVC predict'] / med['VPLClassifier.predict']:.1f}x the "
          f"throughput of PCA(50)+SVC; single-window VPL latency "
          f"{bl.fmt_s(bl.median(lat['VPLClassifier.predict']))}")

    if args.profile:
        print(f"\n## cProfile of one VPLClassifier.predict on {batch} windows\n")
        pr = cProfile.Profile()
        pr.enable()
        vpl.predict(Xb)
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(15)


if __name__ == "__main__":
    main()
