"""The teaching cycle of ``vplnet live --teach``: windows added -> model swapped, wall time.

For a set of N windows (default 200, 1,000 and 5,000) of real images -- the paper-like mixed
domain of ../shared/data (6 LSA16 handshapes as gestures, 5 COIL-100 objects), each window
a source image shifted by up to 2 pixels with gain, offset and noise
(``_benchlib.jittered_batch``), written as PNGs into a set by ``vplnet.data.SetAppender`` --
the running model is trained on the first N - K rows and K new windows of known classes
(default K = 20) are appended.  Then, timed (median of the repeats):

* **label**: one ``SetAppender.append`` (PNG + fsync'd labels.csv row), what a button costs;
* **refit cycle**: ``Teacher.request_refit()`` -> ``poll()`` until the result -> the new
  model file loaded and verified (``load_swap``): the whole background cycle -- the
  teacher's refit worker (spawned, one thread, niced; started with the teacher and warmed
  up before the press), the set read from disk, the candidate and the current
  configuration fitted on every fold (5-fold stratified), the candidate on all N, the
  calibration, the atomic write -- as the loop sees it;
* **cold**: the same cycle on a fresh install -- in a subprocess whose numba cache is an
  empty folder (``NUMBA_CACHE_DIR``, inherited by the worker), one per repeat: the
  teacher started (its worker warming up) as ``vplnet live --teach`` starts it, the loop's
  first frame run meanwhile, the press once the worker is ready; its **warm-up** (teacher
  started -> worker ready) and what numba compiled in it and in the refit (the worker's
  own count, ``RefitResult.jit``); and, to show what it replaced, the cold cycle
  **without the warm-up** (``Teacher(warm_up=False)``: the worker started by the press,
  compiling what the refit runs -- the cycle before issue 20);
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
    python benchmarks/bench_teach.py --sizes 200 --cold-repeats 5   # the cold cycle, 5 times
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import subprocess
import sys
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


def _press(teacher, what):
    """Press 'refit' and wait for the swap: ``(seconds, result)`` -- request -> poll until
    the result -> the new model loaded and verified, as the loop does it (a candidate
    refused as worse: until the result; ``result.accepted`` tells)."""
    t0 = time.perf_counter()
    teacher.request_refit()
    while True:
        accepted = teacher.poll()
        if accepted is not None or (not teacher.refitting
                                    and teacher.results + teacher.failures):
            break
        time.sleep(0.005)
    if not teacher.results:
        raise SystemExit(f"{what}: the refit failed: {teacher.failures}")
    if accepted is not None:
        teacher.load_swap(accepted)
    return time.perf_counter() - t0, teacher.results[-1]


def _cold_child(spec):
    """One cold cycle, in this process (whose numba cache is empty): what ``--_cold``
    runs; prints one ``RESULT {json}`` line."""
    spec = json.loads(spec)
    model = load_model(spec["model"])
    frame = np.load(spec["frame"])
    with SetAppender(spec["set"], window=Window()) as app:
        t0 = time.perf_counter()
        teacher = Teacher(spec["model"], app, every=0, trained_rows=spec["n_old"],
                          warm_up=spec["warm_up"])
        with teacher:
            t1 = time.perf_counter()
            model.assess(frame)  # the loop's first frame, while the worker warms up
            out = {"loop_first_frame_s": time.perf_counter() - t1}
            if spec["warm_up"]:
                report = teacher.wait_ready(1800)
                if report is None or not report["ok"]:
                    raise SystemExit(f"the warm-up failed: {report}")
                out.update(ready_s=time.perf_counter() - t0, warm_up_jit=report["jit"])
            out["cycle_s"], result = _press(teacher, "cold")
            out.update(refit_s=result.seconds, refit_jit=result.jit, accepted=result.accepted)
    print("RESULT " + json.dumps(out), flush=True)


def _cold(model, folder, frame, n_old, warm_up):
    """Run :func:`_cold_child` in a subprocess with a fresh, empty numba cache."""
    with tempfile.TemporaryDirectory(prefix="bench-teach-numba-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        spec = json.dumps({"model": str(model), "set": str(folder), "frame": str(frame),
                           "n_old": n_old, "warm_up": warm_up})
        run = subprocess.run([sys.executable, __file__, "--_cold", spec], env=env,
                             capture_output=True, text=True, check=False)
    lines = [x for x in run.stdout.splitlines() if x.startswith("RESULT ")]
    if run.returncode or not lines:
        raise SystemExit(f"the cold run failed ({run.returncode}):\n{run.stdout}\n{run.stderr}")
    return json.loads(lines[-1][len("RESULT "):])


def _jit(j):
    return f"{j['compiled']} ({j['compile_s']:.1f} s)"


def _counts(jits):
    """'compiled / loaded': the most of the repeats."""
    return f"{max(j['compiled'] for j in jits)} / {max(j['loaded'] for j in jits)}"


def main():
    if len(sys.argv) == 3 and sys.argv[1] == "--_cold":
        return _cold_child(sys.argv[2])
    p = bl.parser(__doc__.splitlines()[0], default_repeats=3)
    p.add_argument("--sizes", default=None, help="comma-separated N (default 200,1000,5000; "
                   "200,1000 with --quick)")
    p.add_argument("--new", type=int, default=20, help="K, the windows added (default 20)")
    p.add_argument("--preset", default="paper", choices=("paper", "recommended"),
                   help="the running model's configuration (default paper: 12, 8, 20 on "
                        "raw windows)")
    p.add_argument("--cold-repeats", type=int, default=None,
                   help="cold cycles per size, with and without the warm-up, each in a "
                        "fresh process with an empty numba cache (default: --repeats; 0: none)")
    args = bl.finish_args(p.parse_args(), 3)
    cold_repeats = args.repeats if args.cold_repeats is None else args.cold_repeats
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
    rows, cold_rows = [], []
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
            ready_s, warm_jit, refit_jit = [], [], []
            with SetAppender(folder, window=Window()) as app:
                for k in range(n_old, n):
                    g, o, s = T[k]
                    t0 = time.perf_counter()
                    app.append(frames[k], gesture=g, object=o, stability=s)
                    label_s.append(time.perf_counter() - t0)
                data = load_image_set(folder)
                Xa, Ta = data.windows(Window()), data.targets
                for _ in range(args.repeats):
                    t0 = time.perf_counter()
                    with Teacher(tmp / f"hands{n}.npz", app, every=0, trained_rows=n_old,
                                 warm_up=n) as teacher:
                        report = teacher.wait_ready(1800)
                        if report is None or not report["ok"]:
                            raise SystemExit(f"N={n}: the warm-up failed: {report}")
                        ready_s.append(time.perf_counter() - t0)
                        warm_jit.append(report["jit"])
                        cyc, result = _press(teacher, f"N={n}")
                        cycle_s.append(cyc)
                        refit_jit.append(result.jit)
                        scores.append((result.score_candidate, result.score_current,
                                       result.seconds, result.accepted))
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
                         f"{scores[0][0]:.3f} vs {scores[0][1]:.3f}"
                         + ("" if scores[0][3] else " (refused: no swap)")))
            print(f"N={n}: cycle {bl.spread(cycle_s)} (worker ready {bl.spread(ready_s)}, "
                  f"numba in its warm-up: {max(j['compiled'] for j in warm_jit)} compiled, "
                  f"{max(j['from_cache'] for j in warm_jit)} from the cache), fit "
                  f"{bl.spread(fit_s)}, partial_fit {bl.spread(partial_s)}", flush=True)
            frame_file = tmp / f"frame{n}.npy"
            np.save(frame_file, Xa[:1])
            cold, before = [], []
            for _ in range(cold_repeats):  # the set is closed: the child opens it
                cold.append(_cold(tmp / f"hands{n}.npz", folder, frame_file, n_old, n))
                before.append(_cold(tmp / f"hands{n}.npz", folder, frame_file, n_old, False))
            if cold:
                c_cyc = [c["cycle_s"] for c in cold]
                c_ready = [c["ready_s"] for c in cold]
                b_cyc = [c["cycle_s"] for c in before]
                med = len(cold) // 2
                cj = sorted(cold, key=lambda c: c["cycle_s"])[med]
                bj = sorted(before, key=lambda c: c["cycle_s"])[med]
                cold_rows.append((
                    n, bl.fmt_s(bl.median(ready_s)), bl.fmt_s(bl.median(cycle_s)),
                    _counts(refit_jit),
                    bl.fmt_s(bl.median(c_ready)), _jit(cj["warm_up_jit"]),
                    f"{cj['warm_up_jit']['from_cache']}",
                    bl.fmt_s(bl.median(c_cyc)),
                    _counts([c["refit_jit"] for c in cold]),
                    bl.fmt_s(bl.median(b_cyc)), _jit(bj["refit_jit"])))
                print(f"N={n}: cold: warm-up {bl.spread(c_ready)}, cycle {bl.spread(c_cyc)}; "
                      f"without the warm-up: cycle {bl.spread(b_cyc)}; loop's first frame "
                      f"{bl.fmt_s(bl.median([c['loop_first_frame_s'] for c in cold]))}",
                      flush=True)
            shutil.rmtree(folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print()
    bl.table(["N windows", "label (1 append)", "refit cycle (added -> swapped)",
              "of it in the worker", "fit on N", "partial_fit K + save + load",
              "cycle / partial", "fit / partial", "score candidate vs current"], rows)
    if cold_rows:
        print()
        print("warm: this process's numba cache as it is (written); cold: a fresh process "
              "with an empty NUMBA_CACHE_DIR per repeat. 'ready': teacher started -> its "
              "worker warmed up; 'cycle': press -> swapped; 'compiled / loaded': numba "
              "kernels the refit compiled / gained (from the cache or compiled), the most "
              "of the repeats.")
        bl.table(["N windows", "warm: ready", "warm: cycle", "warm: refit compiled / loaded",
                  "cold: ready", "cold: warm-up compiled", "cold: warm-up from cache",
                  "cold: cycle", "cold: refit compiled / loaded",
                  "cold, no warm-up: cycle", "cold, no warm-up: refit compiled"], cold_rows)
    bl.print_footer(t_start)


if __name__ == "__main__":
    main()
