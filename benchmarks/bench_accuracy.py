"""Accuracy of the solver configurations, to choose the defaults by measurement.

COIL-20 at 32x32 (1024 pixels), sparse-view split: train on every 4th pose (360 windows,
20 degrees apart), test on the 1080 poses between.  Each configuration is fitted with
several seeds; the table gives the median accuracy and the median fit time.

    python benchmarks/bench_accuracy.py [--seeds 5]
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from vplnet import VPLClassifier

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "coil20" / "coil20_32x32.npz"

CONFIGS = {
    "exact (default): pca=exact, llm=lstsq, wta": {},
    "paper: pca=gha, llm=online, wta": {"pca_solver": "gha", "llm_solver": "online"},
    "pca=gha, llm=lstsq": {"pca_solver": "gha"},
    "pca=exact, llm=online": {"llm_solver": "online"},
    "soft LLM: pca=exact, llm=lstsq, soft": {"llm_mode": "soft"},
    "VQ by plain WTA": {"vq_algorithm": "wta"},
    "plain PCA (n_vq=1)": {"n_vq": 1},
}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    args = parser.parse_args(argv)
    if not DATA.exists():
        sys.exit(f"COIL-20 not found at {DATA}: see ../shared/data/README.md")
    with np.load(DATA) as d:
        X = (d["images"].astype(np.float32) / 255.0).reshape(len(d["images"]), -1)
        y, pose = d["object"], d["pose"]
    train = pose % 4 == 0
    VPLClassifier(2, 2, 2, pca_solver="gha", llm_solver="online").fit(X[:40], y[:40])  # compile
    print(f"COIL-20 sparse-view split: {train.sum()} train / {(~train).sum()} test windows, "
          f"VPL(12, 8, 20), {args.seeds} seeds")
    print(f"{'configuration':45s} {'accuracy':>9s} {'(min-max)':>13s} {'fit s':>7s}")
    for name, kw in CONFIGS.items():
        accs, times = [], []
        for seed in range(args.seeds):
            t = time.perf_counter()
            params = {"n_vq": 12, "n_pca": 8, "n_llm": 20, "random_state": seed, **kw}
            clf = VPLClassifier(**params).fit(X[train], y[train])
            times.append(time.perf_counter() - t)
            accs.append(clf.score(X[~train], y[~train]))
        print(f"{name:45s} {np.median(accs):9.3f} {min(accs):6.3f}-{max(accs):.3f} "
              f"{np.median(times):7.2f}")


if __name__ == "__main__":
    main()
