"""Speed of the compiled HOG descriptor (vplnet.features.HOG) against scikit-image's hog.

Figures (medians over ``--repeats``, all in the same run):

* batch throughput of ``HOG().transform`` on 10,000 float32 windows of 81 x 59 (the
  defaults: 9 orientations, 8 x 8 cells, 2 x 2 blocks, L2-Hys; 1944 features), in windows
  per second, on all numba threads and on one -- goal: >= 50,000 windows/s on 2 cores,
  back to back (calls in a row, as a user's loop over batches runs them);
* ``skimage.feature.hog`` on a subsample of the same windows (``--skimage-windows``, one
  call per window, as a user would loop), and the ratio, paired repeat by repeat (the two
  are timed in turns, so load changes on this shared machine hit both alike);
* float64 windows, and the kernel alone (what ``transform``'s validation and allocation
  add); with the process's CPU time per window, which another process's load inflates less
  than the wall clock (one thread's CPU time per window gives the rate on idle cores);
* single-window latency: median of many ``transform(x[None])`` calls;
* as a sanity check, the largest difference from scikit-image on the subsample.

Data: COIL-20 resized to 59 x 81 (``_benchlib.load_coil20_windows``); the batch is 10,000
windows resampled from all 1440 and jittered (shift +-2 px, gain, offset, noise;
``_benchlib.jittered_batch``).

    python benchmarks/bench_features.py [--quick] [--repeats N] [--threads N]
                                        [--batch N] [--skimage-windows N] [--calls N]
"""

from __future__ import annotations

import gc
import time

import numba
import numpy as np

import _benchlib as bl
from vplnet.features import HOG
from vplnet.features import _hog

GOAL_RATE = 50_000  # windows/s, float32, 81 x 59, all cores of this 2-core machine


def main():
    p = bl.parser(__doc__.splitlines()[0], default_repeats=15)
    p.add_argument("--batch", type=int, default=None, help="batch size (default 10000)")
    p.add_argument("--skimage-windows", type=int, default=None,
                   help="windows scikit-image describes per repeat (default 200)")
    p.add_argument("--calls", type=int, default=None,
                   help="single-window transform calls for the latency (default 2000)")
    p.add_argument("--threads", type=int, default=None,
                   help="numba threads (numba.set_num_threads); default: numba's own")
    args = bl.finish_args(p.parse_args(), default_repeats=15)
    batch = args.batch or (2000 if args.quick else 10_000)
    n_sk = args.skimage_windows or (50 if args.quick else 200)
    calls = args.calls or (200 if args.quick else 2000)
    if args.threads is not None:
        numba.set_num_threads(args.threads)
    t_start = time.perf_counter()
    bl.print_header("HOG descriptor benchmark", args)
    print(f"numba: {numba.get_num_threads()} threads ({numba.config.THREADING_LAYER} layer)\n")
    run(args, batch, n_sk, calls)
    bl.print_footer(t_start)


def time_wall_cpu(fn, repeats):
    """Wall-clock and process CPU seconds of ``repeats`` calls of ``fn()`` after one
    untimed call; the CPU time counts every thread, and less the load of other processes."""
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        gc.collect()
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return wall, cpu


def run(args, batch, n_sk, calls):
    from skimage import __version__ as skimage_version
    from skimage.feature import hog as skimage_hog

    rng = np.random.default_rng(args.seed)
    X_all, obj, _ = bl.load_coil20_windows()
    Xb, _ = bl.jittered_batch(X_all, obj, batch, rng)
    Xb64 = Xb.astype(np.float64)
    sub = Xb[rng.choice(batch, size=min(n_sk, batch), replace=False)]
    hog = HOG().fit(Xb)
    kw = dict(orientations=hog.orientations, pixels_per_cell=hog.pixels_per_cell,
              cells_per_block=hog.cells_per_block, block_norm=hog.block_norm,
              transform_sqrt=hog.transform_sqrt, feature_vector=True)
    print(f"batch: {batch} x {Xb.shape[1]} float32 windows ({Xb.nbytes / 2**20:.0f} MiB), "
          f"{hog.n_features_out_} features each; scikit-image {skimage_version} on {len(sub)} "
          "of them\n")

    def sk():
        return [skimage_hog(x.reshape(hog.window_shape), **kw) for x in sub]

    diff = np.abs(hog.transform(sub).astype(np.float64) - np.stack(sk())).max()
    print(f"sanity: largest |compiled - scikit-image| on the subsample {diff:.2e}\n")

    # -- interleaved: the compiled batch and scikit-image's subsample take turns
    names = ("HOG.transform (compiled)", "skimage.feature.hog")
    fns = {names[0]: lambda: hog.transform(Xb), names[1]: sk}
    for fn in fns.values():
        fn()
    times = {k: [] for k in fns}
    for _ in range(args.repeats):
        for k, fn in fns.items():
            times[k] += bl.time_repeats(fn, 1, warmup=0)
    n_of = {names[0]: batch, names[1]: len(sub)}
    rate = {k: n_of[k] / bl.median(v) for k, v in times.items()}
    paired = bl.median([(batch / a) / (len(sub) / b) for a, b in zip(times[names[0]],
                                                                    times[names[1]])])
    print(f"## Interleaved, {numba.get_num_threads()} numba threads (median of {args.repeats})\n")
    bl.table(["what", "windows", "median", "min..max", "windows/s", "us/window"],
             [[k, n_of[k], bl.fmt_s(bl.median(v)), bl.spread(v), f"{rate[k]:,.0f}",
               f"{1e6 / rate[k]:.1f}"] for k, v in times.items()])
    print(f"compiled / scikit-image: {paired:.0f} x (paired ratio)\n")

    # -- back to back: float32 on all threads and on one, float64, the kernel alone
    starts, edges, ties_up = _hog._bin_tables(hog.orientations)
    h, w = hog.window_shape
    out = np.empty((batch, hog.n_features_out_), dtype=np.float32)
    flags = np.zeros(batch, dtype=np.uint8)
    geometry = (h, w, hog.orientations, *hog.pixels_per_cell, *hog.cells_per_block)

    def kernel():
        _hog._hog_batch(Xb, min(batch, 4 * numba.get_num_threads()), geometry,
                        _hog._NORM_CODES[hog.block_norm], hog.transform_sqrt, starts, edges,
                        not ties_up, np.float32(np.prod(hog.pixels_per_cell)), out, flags)

    threads = numba.get_num_threads()

    def one_thread():
        numba.set_num_threads(1)
        try:
            hog.transform(Xb)
        finally:
            numba.set_num_threads(threads)

    b2b = {"float32 transform": lambda: hog.transform(Xb),
           "float32 kernel alone (no validation, output preallocated)": kernel,
           "float32 transform, 1 numba thread": one_thread,
           "float64 transform": lambda: hog.transform(Xb64)}
    res, cpu = {}, {}
    for k, fn in b2b.items():
        res[k], cpu[k] = time_wall_cpu(fn, args.repeats)
    print(f"## Batch of {batch}, each run back to back (median of {args.repeats}; CPU: the "
          "process's CPU time, all threads, per window)\n")
    base = bl.median(res["float32 transform"])
    bl.table(["what", "median", "min..max", "windows/s", "x float32 transform",
              "CPU per window"],
             [[k, bl.fmt_s(bl.median(v)), bl.spread(v), f"{batch / bl.median(v):,.0f}",
               f"{base / bl.median(v):.2f}", bl.fmt_s(bl.median(cpu[k]) / batch)]
              for k, v in res.items()])
    one = bl.median(res["float32 transform, 1 numba thread"])
    cpu_one = bl.median(cpu["float32 transform, 1 numba thread"]) / batch
    print(f"parallel speed-up on {threads} threads: {one / base:.2f} x; one thread's CPU time "
          f"per window {bl.fmt_s(cpu_one)}, i.e. {threads / cpu_one:,.0f} windows/s on "
          f"{threads} otherwise idle cores\n")

    # -- single-window latency
    singles = [np.ascontiguousarray(Xb[i:i + 1]) for i in range(min(calls, batch))]
    for x in singles[:20]:
        hog.transform(x)
    lat = []
    for x in singles:
        t0 = time.perf_counter()
        hog.transform(x)
        lat.append(time.perf_counter() - t0)
    sk_lat = []
    for x in singles[:min(len(singles), 200)]:
        t0 = time.perf_counter()
        skimage_hog(x.reshape(hog.window_shape), **kw)
        sk_lat.append(time.perf_counter() - t0)
    print(f"## Single-window latency (median of {len(lat)} transform(x[None]) calls; "
          f"scikit-image {len(sk_lat)} calls)\n")
    bl.table(["what", "median", "p90"],
             [["HOG.transform(x[None])", bl.fmt_s(bl.median(lat)),
               bl.fmt_s(float(np.percentile(lat, 90)))],
              ["skimage.feature.hog(x)", bl.fmt_s(bl.median(sk_lat)),
               bl.fmt_s(float(np.percentile(sk_lat, 90)))]])

    b2b_rate = batch / base
    bl.goal(f"compiled HOG >= {GOAL_RATE:,} windows/s (float32 81 x 59, batch {batch}, "
            f"{threads} threads, back to back)", b2b_rate >= GOAL_RATE,
            f"{b2b_rate:,.0f} windows/s (best run {batch / min(res['float32 transform']):,.0f}; "
            f"interleaved with scikit-image {rate[names[0]]:,.0f}); one thread's CPU time "
            f"{bl.fmt_s(cpu_one)} per window; scikit-image {rate[names[1]]:,.0f} windows/s, "
            f"{paired:.0f} x")
    print(f"info: single-window latency {bl.fmt_s(bl.median(lat))} (scikit-image "
          f"{bl.fmt_s(bl.median(sk_lat))}); largest difference from scikit-image {diff:.2e}")


if __name__ == "__main__":
    main()
