"""Shared helpers of the benchmark scripts: data, timing, tables, machine info.

Not part of the package.  The scripts import it as a sibling module (they are
run as ``python benchmarks/bench_X.py``, which puts this folder on sys.path).
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import gc
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

DATA_DIR = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
COIL20 = DATA_DIR / "coil20" / "coil20_32x32.npz"

WINDOW_SHAPE = (59, 81)  # height x width: 81 x 59 pixels as in the paper, 4779 in all
N_PIXELS = WINDOW_SHAPE[0] * WINDOW_SHAPE[1]

# The paper-scale training set: 10 COIL-20 objects x 19 poses = 190 windows
PAPER_OBJECTS = np.arange(1, 11)
PAPER_POSES = np.arange(19) * 72 // 19  # 19 of the 72 turntable poses, ~19 deg apart


# -- data -----------------------------------------------------------------------


def load_coil20_windows():
    """All 1440 COIL-20 images resized to 59 x 81 windows, float32 in [0, 1].

    Returns ``(X, obj, pose)`` with ``X`` of shape (1440, 4779).  Bilinear
    interpolation (``scipy.ndimage.zoom(order=1)``) from 32 x 32.  Exits with
    a clear message when the data folder is missing.
    """
    import scipy.ndimage as ndi

    if not COIL20.exists():
        sys.exit(
            f"benchmark data not found: {COIL20.resolve()}\n"
            "The benchmarks read COIL-20 from ../shared/data relative to the repository "
            "(see ../shared/data/README.md); put coil20/coil20_32x32.npz there."
        )
    with np.load(COIL20) as d:
        images = d["images"].astype(np.float32) / np.float32(255.0)
        obj = d["object"].astype(int)
        pose = d["pose"].astype(int)
    zoom = (1.0, WINDOW_SHAPE[0] / images.shape[1], WINDOW_SHAPE[1] / images.shape[2])
    windows = ndi.zoom(images, zoom, order=1, prefilter=False)
    assert windows.shape[1:] == WINDOW_SHAPE, windows.shape
    np.clip(windows, 0.0, 1.0, out=windows)
    return np.ascontiguousarray(windows.reshape(len(windows), -1), dtype=np.float32), obj, pose


# The paper-like mixed domain of ../shared/data/README.md: LSA16 handshapes 1-6 as gestures,
# five COIL-100 objects in the grip
MIXED_GESTURES = ("five", "four", "horns", "curve", "fingers_together", "double")
MIXED_OBJECTS = ("2", "7", "12", "17", "22")


def mixed_domain(object_pose_step=30):
    """The mixed domain as an ImageSet, with groups (signer / quarter of the turntable).

    ``object_pose_step``: keep the object views whose angle is a multiple of it (30: 12 poses
    per object), or all views with None.  Exits with a clear message without the data.
    """
    import dataclasses

    from vplnet.data import load_image_set, mix_image_sets

    lsa, coil = DATA_DIR / "lsa16", DATA_DIR / "coil100_a"
    for d in (lsa, coil):
        if not (d / "labels.csv").exists():
            sys.exit(f"benchmark data not found: {d.resolve()} (see ../shared/data/README.md)")
    g = load_image_set(lsa, columns={"gesture": "class_name", "group": "subject"})
    g = g.select(np.isin(g.targets[:, 0], MIXED_GESTURES))
    g = dataclasses.replace(g, groups=np.array([f"subject {v}" for v in g.groups], object))
    o = load_image_set(coil, columns={"object": "object", "pose": "angle_deg"})
    keep = np.isin(o.targets[:, 1], MIXED_OBJECTS)
    if object_pose_step is not None:
        keep &= o.poses % object_pose_step == 0
    o = o.select(keep)
    quarter = (o.poses // 90 * 90).astype(int)
    o = dataclasses.replace(o, groups=np.array([f"views {q}-{q + 89} deg" for q in quarter],
                                               dtype=object))
    return mix_image_sets([g, o])


def paper_scale_set(X, obj, pose):
    """The 190 training windows: objects 1-10 x the 19 poses ``PAPER_POSES``."""
    sel = np.flatnonzero(np.isin(obj, PAPER_OBJECTS) & np.isin(pose, PAPER_POSES))
    assert len(sel) == 190, len(sel)
    return np.ascontiguousarray(X[sel]), obj[sel]


def jittered_batch(X, y, n, rng):
    """``n`` windows resampled from ``X`` with jitter: shift, gain, offset, noise.

    Each window is a random row of ``X`` shifted by up to +-2 pixels in each
    direction (zero fill: the background is black), multiplied by a gain in
    [0.9, 1.1], offset by [-0.03, 0.03], plus Gaussian noise of sigma 0.02,
    clipped to [0, 1]; float32, C-contiguous.
    """
    h, w = WINDOW_SHAPE
    pick = rng.integers(len(X), size=n)
    out = np.empty((n, N_PIXELS), dtype=np.float32)
    img = X.reshape(len(X), h, w)
    shifts = rng.integers(-2, 3, size=(n, 2))
    for k in range(n):
        src = img[pick[k]]
        dy, dx = shifts[k]
        dst = np.zeros((h, w), dtype=np.float32)
        ys, yd = (slice(0, h - dy), slice(dy, h)) if dy >= 0 else (slice(-dy, h), slice(0, h + dy))
        xs, xd = (slice(0, w - dx), slice(dx, w)) if dx >= 0 else (slice(-dx, w), slice(0, w + dx))
        dst[yd, xd] = src[ys, xs]
        out[k] = dst.ravel()
    out *= rng.uniform(0.9, 1.1, size=(n, 1)).astype(np.float32)
    out += rng.uniform(-0.03, 0.03, size=(n, 1)).astype(np.float32)
    out += rng.normal(0.0, 0.02, size=out.shape).astype(np.float32)
    np.clip(out, 0.0, 1.0, out=out)
    return out, y[pick]


# -- timing ---------------------------------------------------------------------


def time_repeats(fn, repeats, warmup=1):
    """Wall-clock seconds of ``repeats`` calls of ``fn()`` after ``warmup`` untimed calls."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        gc.collect()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


def median(xs):
    return statistics.median(xs)


def spread(xs):
    """``min..max`` of a list of seconds, for the tables."""
    return f"{fmt_s(min(xs))}..{fmt_s(max(xs))}"


def fmt_s(t):
    if t >= 100:
        return f"{t:.0f} s"
    if t >= 1:
        return f"{t:.2f} s"
    if t >= 1e-3:
        return f"{t * 1e3:.2f} ms"
    return f"{t * 1e6:.1f} us"


# -- report ---------------------------------------------------------------------


def table(header, rows):
    """Print a GitHub-markdown table (so it can be pasted into docs/benchmarks.md)."""
    cols = [list(map(str, c)) for c in zip(header, *rows)]
    widths = [max(len(v) for v in c) for c in cols]
    line = lambda vals: "| " + " | ".join(str(v).ljust(w) for v, w in zip(vals, widths)) + " |"  # noqa: E731
    print(line(header))
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for r in rows:
        print(line(r))
    print()


def goal(name, ok, detail):
    """Print one PASS/FAIL line against a goal; never raises (benchmarks do not fail CI)."""
    print(f"GOAL {'PASS' if ok else 'FAIL'}: {name} -- {detail}")
    return ok


def blas_info():
    try:
        from threadpoolctl import threadpool_info
    except ImportError:  # pragma: no cover
        return "threadpoolctl not installed"
    parts = [f"{p.get('internal_api')} {p.get('version')} ({p.get('user_api')}), "
             f"{p.get('num_threads')} threads" for p in threadpool_info()]
    return "; ".join(parts) or "no BLAS thread pool found"


@contextlib.contextmanager
def blas_threads(n):
    """Limit the BLAS threads to ``n`` (no-op for ``None`` or without threadpoolctl)."""
    if n is None:
        yield
        return
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover
        print("threadpoolctl not installed: --blas-threads ignored")
        yield
        return
    with threadpool_limits(limits=n, user_api="blas"):
        yield


def cpu_model():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def git_revision():
    """Short commit of the checkout, with ``+dirty`` when src/ has uncommitted changes."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root,
                             capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "src"], cwd=root,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return rev + (" +dirty src/" if dirty else "")


def print_header(title, args):
    import numba
    import scipy
    import sklearn

    import vplnet

    print(f"# {title}")
    print(f"command : python {' '.join([os.path.relpath(sys.argv[0])] + sys.argv[1:])}")
    print(f"date    : {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}")
    load = f"{os.getloadavg()[0]:.2f}" if hasattr(os, "getloadavg") else "?"
    print(f"machine : {os.cpu_count()} cores, {cpu_model()}, {platform.system()} "
          f"{platform.release()}; load average at start {load}")
    print(f"code    : vplnet commit {git_revision()}")
    print(f"software: Python {platform.python_version()}, numpy {np.__version__}, scipy "
          f"{scipy.__version__}, scikit-learn {sklearn.__version__}, numba {numba.__version__}, "
          f"vplnet {vplnet.__version__}")
    print(f"BLAS    : {blas_info()}")
    print(f"mode    : {'quick' if args.quick else 'full'}, repeats={args.repeats}")
    print()


def print_footer(t_start):
    load = f"{os.getloadavg()[0]:.2f}" if hasattr(os, "getloadavg") else "?"
    print(f"\ntotal {time.perf_counter() - t_start:.0f} s; load average at end {load}")


def parser(description, default_repeats):
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--quick", action="store_true",
                   help="small sizes and few repeats (a smoke run; figures are not the goal's)")
    p.add_argument("--repeats", type=int, default=None,
                   help=f"timed repeats per figure (default {default_repeats}, 2 with --quick)")
    p.add_argument("--blas-threads", type=int, default=None,
                   help="limit the BLAS thread pool (threadpoolctl); default: leave it as is")
    p.add_argument("--seed", type=int, default=0, help="seed of data jitter and models")
    return p


def finish_args(args, default_repeats):
    if args.repeats is None:
        args.repeats = 2 if args.quick else default_repeats
    if args.repeats < 1:
        sys.exit("--repeats must be >= 1")
    return args


# -- large sets, memory, records ----------------------------------------------------


def jittered_matrix(X, y, n, rng, chunk=4096):
    """``n`` jittered windows (:func:`jittered_batch`) built ``chunk`` rows at a time.

    Returns ``(out, labels)``: ``out`` a preallocated C-contiguous float32 array of shape
    ``(n, X.shape[1])``.  ``jittered_batch`` makes float64 temporaries of its batch's size,
    so building a large set in one call would need several times the set's memory; in
    chunks the extra memory stays at a few hundred MB whatever ``n``.
    """
    out = np.empty((n, X.shape[1]), dtype=np.float32)
    labels = np.empty(n, dtype=np.asarray(y).dtype)
    for start in range(0, n, chunk):
        stop = min(n, start + chunk)
        out[start:stop], labels[start:stop] = jittered_batch(X, y, stop - start, rng)
    return out, labels


def proc_status_bytes(field):
    """A memory line of /proc/self/status (``"VmRSS"``, ``"VmHWM"``) in bytes; NaN elsewhere.

    ``VmHWM`` is the peak resident memory of this process's own address space.  Unlike
    ``getrusage(RUSAGE_SELF).ru_maxrss`` it does not start at the parent's resident memory
    when the process was spawned (Linux carries that over through exec).
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return float("nan")


def write_json_atomic(path, obj):
    """Write ``obj`` as JSON to ``path`` through a temporary file and ``os.replace``."""
    import json
    import tempfile

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(obj, fh, indent=1)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def goal_skipped(name, why):
    """Print the line of a goal that this run could not measure (neither PASS nor FAIL)."""
    print(f"GOAL SKIP: {name} -- {why}")
