"""Training on a set far larger than memory: 100,000 images through ``partial_fit``.

Writes a labelled image set of N files (default 100,000 PNG windows of 81 x 59) made from
the paper-like mixed domain of ../shared/data -- 6 LSA16 handshapes as gestures and 5
COIL-100 objects -- each a source image shifted by up to 3 pixels, with a brightness gain in
[0.85, 1.15] and grey noise (sigma 0.02).  The sources are split 80 / 20: the training
variants come from the first part, a held-out set of 2,000 variants from the other, so the
accuracy is on images of views the model never saw.

Then, in a fresh process per size (so that its peak resident memory is its own), it reads
the set with ``vplnet.data.load_image_set`` (labels in memory, images decoded lazily),
streams it with ``ImageSet.iter_batches`` and trains ``HandCameraClassifier(12, 8, 20)`` by
``partial_fit`` -- for the first 10,000 and for all N images -- and prints the peak resident
memory, the time and the held-out accuracy next to what the whole set would take as one
float32 matrix (N x 4779 x 4 bytes; ``fit`` needs that and more).

    python benchmarks/bench_streaming.py                 # 100,000 images in a temp folder
    python benchmarks/bench_streaming.py --n 20000 --dir /tmp/stream20k --keep
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import _benchlib as bl

N_TEST = 2000
BATCH = 1000


def _rss_mb():
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _sources():
    """Windows (float32) and target rows of the mixed domain's source images (all views)."""
    from vplnet.data import Window

    mixed = bl.mixed_domain(object_pose_step=None)
    return mixed.windows(Window()), mixed.targets


def _variant(src, rng):
    h, w = bl.WINDOW_SHAPE
    img = src.reshape(h, w)
    dx, dy = rng.integers(-3, 4, size=2)
    pad = np.pad(img, 3, mode="edge")
    img = pad[3 + dy:3 + dy + h, 3 + dx:3 + dx + w]
    img = img * rng.uniform(0.85, 1.15) + rng.normal(0.0, 0.02, size=img.shape)
    return np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)


def write_set(folder, n, seed=0):
    """The image set of ``n`` training variants and the held-out windows (.npz)."""
    from PIL import Image

    X, T = _sources()
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(X))
    cut = int(0.8 * len(X))
    train_src, test_src = order[:cut], order[cut:]
    folder = Path(folder)
    (folder / "images").mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with open(folder / "labels.csv", "w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(["file", "gesture", "object", "stability"])
        for i in range(n):
            s = train_src[rng.integers(len(train_src))]
            name = f"images/{i:06d}.png"
            Image.fromarray(_variant(X[s], rng)).save(folder / name, compress_level=1)
            out.writerow([name, T[s, 0], T[s, 1], T[s, 2]])
            if (i + 1) % 20000 == 0:
                print(f"  wrote {i + 1:,} images ({time.perf_counter() - t0:.0f} s)",
                      file=sys.stderr, flush=True)
    test = test_src[rng.integers(len(test_src), size=N_TEST)]
    Xt = np.stack([_variant(X[s], rng) for s in test]).reshape(N_TEST, -1)
    np.savez(folder / "heldout.npz", X=Xt, targets=T[test].astype(str))
    return time.perf_counter() - t0


def train(folder, limit, batch):
    """Child process: stream the first ``limit`` images into partial_fit; print JSON."""
    from vplnet import HandCameraClassifier, scene_accuracy
    from vplnet.data import Window, load_image_set

    image_set = load_image_set(folder)
    image_set = image_set.select(np.arange(min(limit, len(image_set))))
    classes = {t: sorted(set(image_set.targets[:, k]) - {""})
               for k, t in enumerate(("gesture", "object", "stability"))}
    model = HandCameraClassifier(12, 8, 20, random_state=0)
    rss0 = _rss_mb()
    t0 = time.perf_counter()
    for Xb, Yb in image_set.iter_batches(Window(), batch_size=batch):
        model.partial_fit(Xb, Yb, classes=classes)
    seconds = time.perf_counter() - t0
    with np.load(Path(folder) / "heldout.npz") as d:
        Xt = d["X"].astype(np.float32) / np.float32(255.0)
        Tt = d["targets"]
    acc = scene_accuracy(Tt, model.predict(Xt))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"n": len(image_set), "seconds": seconds, "rss_before_mb": rss0,
                      "peak_rss_mb": peak, "heldout_scene_accuracy": acc,
                      "n_samples_seen": int(model.n_samples_seen_)}))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n", type=int, default=100_000, help="images to write (default 100,000)")
    p.add_argument("--batch", type=int, default=BATCH, help=f"batch size (default {BATCH})")
    p.add_argument("--dir", default=None, help="folder for the set (default: a temp folder)")
    p.add_argument("--keep", action="store_true", help="keep the folder afterwards")
    p.add_argument("--train", metavar="DIR", help=argparse.SUPPRESS)
    p.add_argument("--limit", type=int, default=None, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.train:
        train(args.train, args.limit, args.batch)
        return
    folder = Path(args.dir) if args.dir else Path(tempfile.mkdtemp(prefix="vplnet-stream-"))
    try:
        if not (folder / "labels.csv").exists() or sum(1 for _ in open(folder / "labels.csv")) \
                != args.n + 1:
            print(f"writing {args.n:,} images to {folder} ...", file=sys.stderr, flush=True)
            wrote = write_set(folder, args.n)
            print(f"  {args.n:,} images in {wrote:.0f} s ({args.n / wrote:,.0f} images/s)",
                  file=sys.stderr)
        sizes = sorted({min(10_000, args.n), args.n})
        rows = []
        for n in sizes:
            out = subprocess.run(
                [sys.executable, __file__, "--train", str(folder), "--limit", str(n),
                 "--batch", str(args.batch)], capture_output=True, text=True, check=True,
                env={**os.environ, "PYTHONPATH": str(Path(__file__).parent)})
            r = json.loads(out.stdout.strip().splitlines()[-1])
            matrix_mb = r["n"] * bl.N_PIXELS * 4 / 2**20
            rows.append([f"{r['n']:,}", f"{r['seconds']:.1f} s",
                         f"{r['n'] / r['seconds']:,.0f}", f"{r['rss_before_mb']:.0f} MB",
                         f"{r['peak_rss_mb']:.0f} MB", f"{matrix_mb:,.0f} MB",
                         f"{100 * r['heldout_scene_accuracy']:.1f} %"])
            print(f"  trained on {r['n']:,}: {r['seconds']:.1f} s, peak {r['peak_rss_mb']:.0f} MB",
                  file=sys.stderr, flush=True)
        print(f"vplnet streaming benchmark: HandCameraClassifier(12, 8, 20).partial_fit, "
              f"batches of {args.batch}, buffer 2000 ({bl.cpu_model()}, {os.cpu_count()} CPUs)")
        bl.table(["images", "training", "images/s", "RSS before", "peak RSS",
                        "as one float32 matrix", "held-out gesture+object"], rows)
        print("peak RSS: the training process's maximum resident memory (imports, labels, "
              "buffer, one batch, the nets); the matrix column is what the set takes in "
              "memory as X for fit.")
    finally:
        if not args.keep and not args.dir:
            shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
