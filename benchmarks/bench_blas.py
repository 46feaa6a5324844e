"""The demo's table under every OpenBLAS kernel this machine can run: identical, or the range.

OpenBLAS picks its kernels by CPU (``DYNAMIC_ARCH``): an AVX-512 Xeon and an AVX2 EPYC sum
the same products in different orders, so every BLAS and LAPACK result differs in its last
bits, and an eigenvector may come back with the other sign.  Where such a difference
becomes a decision -- a winner among reference vectors, a random jump drawn in eigenvector
coordinates, a cell's null directions -- the whole fit goes another way and the table moves
(issue 20: 73.2 % here against 74.7 % on the Xeon for the paper's VPL).  The fits now fix
those decisions by convention (``vplnet.nets._common.orient_rows``, the fixed completion in
``SangerPCA``); this script checks it.

For each core type it runs ``vplnet demo`` (or ``vplnet demo --scene synthetic``) in a
subprocess with ``OPENBLAS_CORETYPE`` set -- numpy's and scipy's OpenBLAS both read it at
load -- and ``OPENBLAS_L2_SIZE`` removed, reports the kernel the child actually got
(threadpoolctl), and compares the printed tables line by line: every rate, the gestures and
objects counts, the outcome rates.  ``--numba`` adds runs with ``NUMBA_CPU_NAME=generic``
(numba's kernels compiled for a baseline x86-64 instead of this CPU).

Tests and CI never set ``OPENBLAS_CORETYPE`` (the machine may set it to avoid a broken
kernel); only this benchmark does, one child process at a time.

    python benchmarks/bench_blas.py                        # the simulated demo, 5 core types
    python benchmarks/bench_blas.py --scene synthetic      # the 2-D set
    python benchmarks/bench_blas.py --cores Haswell,Prescott --quick
"""

import argparse
import json
import os
import re
import subprocess
import sys
import time

import _benchlib as bl

# the x86-64 kernels of OpenBLAS's DYNAMIC_ARCH builds, oldest first, with the CPU flags each
# needs: a core type the CPU lacks the instructions of would crash the child
CORE_TYPES = {
    "Prescott": {"pni"},  # SSE3 (cpuinfo calls it pni)
    "Nehalem": {"sse4_2"},
    "Sandybridge": {"avx"},
    "Haswell": {"avx2", "fma"},
    "Zen": {"avx2", "fma"},
    "SkylakeX": {"avx512f", "avx512bw", "avx512vl"},
    "Cooperlake": {"avx512_bf16"},
    "SapphireRapids": {"amx_tile"},
}

_PROBE = ("import json, numpy, scipy.linalg, threadpoolctl; "
          "print(json.dumps(sorted({p.get('architecture') or '?' for p in "
          "threadpoolctl.threadpool_info() if p.get('internal_api') == 'openblas'})))")


def cpu_flags():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def child_env(core=None, numba_cpu=None):
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE",
                                                           "OPENBLAS_L2_SIZE")}
    if core:
        env["OPENBLAS_CORETYPE"] = core
    if numba_cpu:
        env["NUMBA_CPU_NAME"] = numba_cpu
    return env


def kernels_of(env):
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                         text=True, check=True).stdout
    return ", ".join(json.loads(out))


_RATE = re.compile(r"\d+(?:\.\d+)? %|\d+/\d+")


_TIME = re.compile(r"\s+\d+(?:\.\d+)? s\b")


def table_of(stdout):
    """The lines of the demo's output that carry results (the table's rows and the outcome
    rates: every line with a rate), the time column taken out."""
    return [_TIME.sub("", line).rstrip() for line in stdout.splitlines()
            if " %" in line and not line.startswith(("wall", "note"))]


def figures_of(lines):
    return [_RATE.findall(line) for line in lines]


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cores", default=None,
                   help="comma-separated OpenBLAS core types (default: every x86-64 one "
                        "this CPU has the instructions for)")
    p.add_argument("--scene", choices=("sim", "synthetic"), default="sim")
    p.add_argument("--quick", action="store_true", help="the demo's --quick set")
    p.add_argument("--numba", action="store_true",
                   help="also NUMBA_CPU_NAME=generic (numba compiled for baseline x86-64)")
    p.add_argument("--n-jobs", type=int, default=2)
    p.add_argument("--out-dir", default=None,
                   help="also write each run's whole output to OUT_DIR/<run>.txt")
    p.add_argument("--repeats", type=int, default=1)  # for print_header
    args = p.parse_args()
    bl.print_header("vplnet demo under every OpenBLAS kernel", args)

    flags = cpu_flags()
    if args.cores:
        cores = [c.strip() for c in args.cores.split(",") if c.strip()]
    else:
        cores = [c for c, need in CORE_TYPES.items() if need <= flags]
    skipped = [c for c in CORE_TYPES if c not in cores]
    print(f"core types run: {', '.join(cores)}" + (f"; not run (this CPU lacks their "
          f"instructions, or not asked): {', '.join(skipped)}" if skipped else ""))
    runs = [(c, None) for c in cores]
    if args.numba:
        runs += [(cores[-1], "generic")]
    demo = [sys.executable, "-m", "vplnet", "demo", "--scene", args.scene,
            "--n-jobs", str(args.n_jobs)] + (["--quick"] if args.quick else [])
    print(f"each: OPENBLAS_CORETYPE=<core> {' '.join(['python'] + demo[1:])}")
    print()

    t_start = time.perf_counter()
    tables, rows = {}, []
    for core, numba_cpu in runs:
        env = child_env(core, numba_cpu)
        name = core + (f" + NUMBA_CPU_NAME={numba_cpu}" if numba_cpu else "")
        got = kernels_of(env)
        t0 = time.perf_counter()
        proc = subprocess.run(demo, env=env, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            print(f"{name}: the demo failed (exit {proc.returncode}): "
                  f"{proc.stderr.strip().splitlines()[-1:]}")
            continue
        tables[name] = table_of(proc.stdout)
        if args.out_dir:
            os.makedirs(args.out_dir, exist_ok=True)
            with open(os.path.join(args.out_dir, re.sub(r"[^\w.-]+", "_", name) + ".txt"),
                      "w") as f:
                f.write(proc.stdout)
        rows.append([name, got, f"{wall:.0f} s"])
    bl.table(["run", "OpenBLAS kernel the child got", "demo wall"], rows)
    print()
    if not tables:
        bl.goal("the demo's table identical under every kernel", False, "no run succeeded")
        return 0
    first_name, first = next(iter(tables.items()))
    print(f"the table under {first_name}:")
    print("\n".join(first))
    print()
    differing = {n: t for n, t in tables.items() if t != first}
    if not differing:
        bl.goal("the demo's table identical under every kernel", True,
                f"{len(tables)} runs, {len(first)} result lines each, every figure equal")
    else:
        # the range of every figure over the runs, line by line
        print("figures that move (min .. max over the runs):")
        all_figs = [figures_of(t) for t in tables.values()]
        for i, line in enumerate(first):
            cells = list(zip(*[f[i] for f in all_figs if i < len(f)]))
            moved = [f"{min(c)} .. {max(c)}" for c in cells if len(set(c)) > 1]
            if moved:
                print(f"  {line[:60]}...: {'; '.join(moved)}")
        bl.goal("the demo's table identical under every kernel", False,
                f"{len(differing)} of {len(tables)} runs differ from {first_name}: "
                f"{', '.join(differing)}")
    bl.print_footer(t_start)
    return 0


if __name__ == "__main__":
    sys.exit(main())
