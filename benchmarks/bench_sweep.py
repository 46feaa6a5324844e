"""Wall time of one ``vplnet sweep`` run locally (joblib) and on a Dask LocalCluster.

Runs the same ``vplnet sweep`` command line twice -- first with ``--n-jobs N`` on this
machine, then with ``--scheduler`` pointing at a ``dask.distributed.LocalCluster`` of N
single-threaded worker processes on 127.0.0.1 started here -- each with a fresh results
file, checks that the two results files hold the same rows, and prints both wall times
(the cluster's start-up separately).  Every argument after ``--`` goes to ``vplnet sweep``
unchanged (DATASET, grid, protocol, ``--plot`` ...; the plot is drawn by the local run).

    python benchmarks/bench_sweep.py --workers 2 --out-dir /tmp/bench_sweep -- \\
        --n-pca 4,6,8,12,16,24 --protocol stratified --n-splits 10 --plot fig8.png
"""

from __future__ import annotations

import argparse
import os
import sys
import time


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2, help="joblib workers / Dask workers")
    p.add_argument("--out-dir", required=True, help="folder for the two results files")
    p.add_argument("--skip-local", action="store_true", help="only the Dask run")
    p.add_argument("sweep_args", nargs=argparse.REMAINDER,
                   help="-- then the arguments of vplnet sweep")
    args = p.parse_args(argv)
    rest = args.sweep_args[1:] if args.sweep_args[:1] == ["--"] else args.sweep_args

    from distributed import LocalCluster

    from vplnet.cli import main as vplnet
    from vplnet.evaluation import SweepResult

    os.makedirs(args.out_dir, exist_ok=True)
    local = os.path.join(args.out_dir, "local.csv")
    dask = os.path.join(args.out_dir, "dask.csv")
    times = {}
    if not args.skip_local:
        t = time.perf_counter()
        rc = vplnet(["sweep", *rest, "--n-jobs", str(args.workers), "--out", local,
                     "--overwrite", "--quiet"])
        times["local"] = time.perf_counter() - t
        if rc:
            return rc
    no_plot = []
    skip = False
    for a in rest:  # the Dask run draws no plot
        if skip:
            skip = False
            continue
        if a == "--plot":
            skip = True
            continue
        if not a.startswith("--plot="):
            no_plot.append(a)
    t = time.perf_counter()
    with LocalCluster(n_workers=args.workers, threads_per_worker=1, host="127.0.0.1",
                      processes=True, dashboard_address=None) as cluster:
        times["cluster start"] = time.perf_counter() - t
        t = time.perf_counter()
        rc = vplnet(["sweep", *no_plot, "--scheduler", cluster.scheduler_address,
                     "--out", dask, "--overwrite", "--quiet"])
        times["dask"] = time.perf_counter() - t
    if rc:
        return rc
    print()
    for k, v in times.items():
        print(f"{k}: {v:.1f} s")
    if not args.skip_local:
        same = SweepResult.from_file(local).rows == SweepResult.from_file(dask).rows
        print(f"local and Dask rows identical: {same}")
        if not same:
            return 1
    print(f"{os.cpu_count()} CPUs; the machine may be shared (see load average): "
          f"{os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
