"""The teaching cycle of ``vplnet live --teach``: windows added -> model swapped, wall time.

For a set of N windows (default 200, 1,000 and 5,000) of real images -- the paper-like mixed
domain of ../shared/data (6 LSA16 handshapes as gestures, 5 COIL-100 objects), each window
a source image shifted by up to 2 pixels with gain, offset and noise
(``_benchlib.jittered_batch``), written as PNGs into a set by ``vplnet.data.SetAppender`` --
the running model is trained on the first N - K rows and K new windows of known classes
(default K = 20) are appended.  Then, timed (median of the repeats):

* **label**: one ``SetAppender.append`` (PNG + fsync'd labels.csv row), what a button costs;
* **refit cycle**: ``Teacher.request_refit()`` -> ``poll()`` until the result -> the new
  model file loaded and verified (``load_swap``): the whole background cycle -- a spawned
  child (one thread, niced), the set read from disk, the candidate and the current
  configuration fitted on every fold (5-fold stratified), the candidate on all N, the
  calibration, the atomic write -- as the loop sees it;
* **fit on N**: one ``fit`` of the configuration on all N windows, in this process, one
  thread (the part of the cycle that is the refit itself);
* **partial_fit**: the running model ``partial_fit`` on the K new windows, written and
  loaded again -- exact where it applies (after the buffer, windows of known classes train
  only the LLM experts, as least squares on all windows seen; a new class needs the
  refit), but with no cross-validated score to decide on.  It needs the model object that
  was trained (a copy of it here): a model loaded from a file keeps no training
  statistics, and ``partial_fit`` refuses it -- so in ``live --teach``, whose model comes
  from a file, this path would need a process that keeps the fitted model between cycles.

    python benchmarks/bench_teach.py                       # 200 / 1,000 / 5,000, 3 repeats
    python benchmarks/bench_teach.py --quick               # 200 / 1,000, 2 repeats
    python benchmarks/bench_teach.py --sizes 5000 --preset recommended
"""

from __future__ import annotations

import copy
import shutil
import tempfile
import time
from pathlib import Path

import _benchlib as bl
import numba
import numpy as np
from threadpoolctl import threadpool_limits

from vplnet import make_classifier
from vplnet.data import SetAppender, Window, load_image_set
from vplnet.io import load_model, save_model
from vplnet.live import Teacher


def _set_of(folder, X, T, n_old):
    """The set on disk (X as 8-bit frames; the window is the frame) and the windows read
    back from it (what the child reads)."""
    frames = np.round(X.reshape(len(X), *bl.WINDOW_SHAPE) * 255).astype(np.uint8)
    with SetAppender(folder, window=Window()) as app:
        for im, (g, o, s) in zip(frames[:n_old], T[:n_old]):
            app.append(im, gesture=g, object=o, stability=s)
    data = load_image_set(folder)
    return frames, data.windows(Window()), data.targets


def _one_thread(fn):
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        with threadpool_limits(limits=1):
            return fn()
    finally:
        numba.set_num_threads(before)


def main():
    p = bl.parser(__doc__.splitlines()[0], default_repeats=3)
    p.add_argument("--sizes", default=None, help="comma-separated N (default 200,1000,5000; "
                   "200,1000 with --quick)")
    p.add_argument("--new", type=int, default=20, help="K, the windows added (default 20)")
    p.add_argument("--preset", default="paper", choices=("paper", "recommended"),
                   help="the running model's configuration (default paper: 12, 8, 20 on "
                        "raw windows)")
    args = bl.finish_args(p.parse_args(), 3)
    sizes = [int(s) for s in (args.sizes or ("200,1000" if args.quick
                                               else "200,1000,5000")).split(",")]
    t_start = time.perf_counter()
    bl.print_header("The teaching cycle: windows added -> model swapped", args)
    base = bl.mixed_domain()
    Xs = base.windows(Window())
    print(f"data: {len(Xs)} source images of the mixed domain ({len(set(base.targets[:, 0]) - {''})} "
          f"gestures, {len(set(base.targets[:, 1]) - {''})} objects), jittered to N windows; "
          f"K = {args.new} new windows of known classes; model: preset {args.preset}")
    rng = np.random.default_rng(args.seed)
    rows = []
    tmp = Path(tempfile.mkdtemp(prefix="bench-teach-"))
    try:
        for n in sizes:
            X, pick = bl.jittered_batch(Xs, np.arange(len(Xs)), n, rng)
            T = base.targets[pick]
            folder = tmp / f"set{n}"
            n_old = n - args.new
            frames, Xr, Tr = _set_of(folder, X, T, n_old)
            model = make_classifier(args.preset, random_state=args.seed)
            model = _one_thread(lambda m=model, X=Xr, T=Tr: m.fit(X, T))
            save_model(model, tmp / f"hands{n}.npz", window=Window())
            label_s, cycle_s, fit_s, partial_s, scores = [], [], [], [], []
            with SetAppender(folder, window=Window()) as app:
                for k in range(n_old, n):
                    g, o, s = T[k]
                    t0 = time.perf_counter()
                    app.append(frames[k], gesture=g, object=o, stability=s)
                    label_s.append(time.perf_counter() - t0)
                data = load_image_set(folder)
                Xa, Ta = data.windows(Window()), data.targets
                for _ in range(args.repeats):
                    with Teacher(tmp / f"hands{n}.npz", app, every=0,
                                 trained_rows=n_old) as teacher:
                        t0 = time.perf_counter()
                        teacher.request_refit()
                        while True:
                            result = teacher.poll()
                            if result is not None or (not teacher.refitting
                                                      and teacher.results + teacher.failures):
                                break
                            time.sleep(0.005)
                        if result is None:
                            raise SystemExit(f"N={n}: no swap: {teacher.failures or teacher.results}")
                        teacher.load_swap(result)
                        cycle_s.append(time.perf_counter() - t0)
                        scores.append((result.score_candidate, result.score_current,
                                       result.seconds))
                for _ in range(args.repeats):
                    t0 = time.perf_counter()
                    _one_thread(lambda X=Xa, T=Ta: make_classifier(
                        args.preset, random_state=args.seed).fit(X, T))
                    fit_s.append(time.perf_counter() - t0)
                for r in range(args.repeats):
                    t0 = time.perf_counter()
                    m = copy.deepcopy(model)  # in memory: a loaded model keeps no statistics
                    _one_thread(lambda m=m, X=Xa[n_old:], T=Ta[n_old:]: m.partial_fit(X, T))
                    save_model(m, tmp / f"partial{n}.npz", window=Window())
                    load_model(tmp / f"partial{n}.npz")
                    partial_s.append(time.perf_counter() - t0)
            cyc, fit, part = bl.median(cycle_s), bl.median(fit_s), bl.median(partial_s)
            child = bl.median([s[2] for s in scores])
            rows.append((n, bl.fmt_s(bl.median(label_s)), bl.fmt_s(cyc), bl.fmt_s(child),
                         bl.fmt_s(fit), bl.fmt_s(part), f"{cyc / part:.0f}x",
                         f"{fit / part:.1f}x",
                         f"{scores[0][0]:.3f} vs {scores[0][1]:.3f}"))
            print(f"N={n}: cycle {bl.spread(cycle_s)}, fit {bl.spread(fit_s)}, "
                  f"partial_fit {bl.spread(partial_s)}", flush=True)
            shutil.rmtree(folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print()
    bl.table(["N windows", "label (1 append)", "refit cycle (added -> swapped)",
              "of it in the child", "fit on N", "partial_fit K + save + load",
              "cycle / partial", "fit / partial", "score candidate vs current"], rows)
    bl.print_footer(t_start)


if __name__ == "__main__":
    main()
