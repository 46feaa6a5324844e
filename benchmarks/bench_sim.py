"""Benchmark of the simulated hand camera: frames per second of generation, and the demo.

Sections (``--sections``):

* ``frames``: one ``HandCameraScene`` in this process -- a gesture frame (pose + render), a
  grasp episode (about 900 physics steps + one render), a bare ``render()``; medians over
  ``--repeats`` runs of a batch.
* ``generate``: ``generate_set`` of the paper-sized set (130 gestures + 60 grasps, 162 x 118;
  ``--quick``: 24 + 10) with 1 and with 2 worker processes, into a temporary folder; frames
  per second over all images (including process start-up and PNG writing).
* ``demo``: ``vplnet demo`` (the paper's leave-one-out table on the simulated set) in a
  subprocess, with an empty cache (generation included) and again with the cache filled
  (``--quick`` runs ``demo --quick``).

* ``conditions`` (not run by default): ``HandCameraClassifier(12, 8, 20)`` trained on the
  paper-condition set (seed 0, 130 + 60), tested on sets of 60 gestures + 30 grasps (seed 1)
  generated under each preset condition: what breaks when background or light change.

Goals: generation >= 10 frames/s with one process; the demo (fresh cache) within 5 minutes.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _benchlib as bl

os.environ.setdefault("MUJOCO_GL", "egl")


def bench_frames(args):
    from vplnet.sim import GESTURES, OBJECTS, HandCameraScene
    from vplnet.sim._grasp import draw_grasp, run_grasp

    print("## one scene in this process")
    scene = HandCameraScene()
    rng = np.random.default_rng(args.seed)
    n = 6 if args.quick else 30

    def gestures():
        for k in range(n):
            scene.reset()
            scene.show_gesture(GESTURES[k % 6], rng)
            scene.render()

    def grasps():
        for k in range(n // 3):
            run_grasp(scene, draw_grasp(list(OBJECTS)[k % 5], rng))

    def renders():
        for _ in range(n):
            scene.render()

    rows = []
    for label, fn, count in (("gesture frame (pose + render)", gestures, n),
                             ("grasp episode (physics + render)", grasps, n // 3),
                             ("render() only, 162 x 118", renders, n)):
        t = bl.time_repeats(fn, args.repeats)
        per = bl.median(t) / count
        rows.append([label, bl.fmt_s(per), f"{1 / per:.1f}", bl.spread([x / count for x in t])])
    bl.table(["what", "median per frame", "frames/s", "range"], rows)
    scene.close()


def bench_generate(args):
    from vplnet.sim._generate import generate_set

    print("## generate_set")
    n_g, n_o = (24, 10) if args.quick else (130, 60)
    rows, fps1, fps2 = [], None, None
    for jobs in (1, 2):
        times = []
        for r in range(args.repeats):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                generate_set(Path(tmp) / "set", n_g, n_o, seed=args.seed, n_jobs=jobs)
                times.append(time.perf_counter() - t0)
        med = bl.median(times)
        fps = (n_g + n_o) / med
        if jobs == 1:
            fps1 = fps
        else:
            fps2 = fps
        rows.append([f"{n_g} gestures + {n_o} grasps", jobs, bl.fmt_s(med), f"{fps:.1f}",
                     bl.spread(times)])
    bl.table(["set", "workers", "median wall", "frames/s", "range"], rows)
    if not args.quick:
        bl.goal("generation >= 10 frames/s with one process", fps1 >= 10,
                f"{fps1:.1f} frames/s (2 workers: {fps2:.1f})")


def bench_demo(args):
    print("## vplnet demo (subprocess)")
    argv = [sys.executable, "-m", "vplnet", "demo"] + (["--quick"] if args.quick else [])
    rows, fresh = [], None
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, VPLNET_CACHE_DIR=cache)
        for label in ("fresh cache (generation + LOO)", "cache filled (LOO only)"):
            t0 = time.perf_counter()
            out = subprocess.run(argv, env=env, capture_output=True, text=True, check=False)
            wall = time.perf_counter() - t0
            if out.returncode != 0:
                print(out.stderr)
                sys.exit(f"vplnet demo failed with exit code {out.returncode}")
            if fresh is None:
                fresh = wall
                table_lines = [ln for ln in out.stdout.splitlines()
                               if ln.startswith(("classifier", "VPL", "plain", "---"))]
            rows.append([label, bl.fmt_s(wall)])
    bl.table(["demo", "wall"], rows)
    print("\n".join(table_lines))
    print()
    if not args.quick:
        bl.goal("demo with a fresh cache within 5 minutes", fresh <= 300, bl.fmt_s(fresh))


def bench_conditions(args):
    from vplnet import HandCameraClassifier, scene_accuracy, stability_accuracy
    from vplnet.data import Window, load_image_set
    from vplnet.sim import CONDITION_PRESETS
    from vplnet.sim._generate import generate_set

    print("## trained on the paper's conditions, tested under others")
    n_g, n_o = (24, 10) if args.quick else (130, 60)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        generate_set(tmp / "train", n_g, n_o, seed=args.seed)
        train = load_image_set(tmp / "train")
        clf = HandCameraClassifier(12, 8, 20, random_state=args.seed)
        clf.fit(train.windows(Window()), train.targets)
        for name in CONDITION_PRESETS:
            generate_set(tmp / name, n_g // 2 or 6, n_o // 2 or 5, seed=args.seed + 1,
                         conditions=name)
            test = load_image_set(tmp / name)
            pred = clf.predict(test.windows(Window()))
            rows.append([name, f"{100 * scene_accuracy(test.targets, pred):.1f} %",
                         f"{100 * stability_accuracy(test.targets, pred):.1f} %"])
    bl.table(["test conditions", "gesture+object", "stability"], rows)


def main():
    p = bl.parser(__doc__.splitlines()[0], default_repeats=3)
    p.add_argument("--sections", default="frames,generate,demo",
                   help="comma-separated: frames, generate, demo, conditions (default: "
                        "frames,generate,demo)")
    args = bl.finish_args(p.parse_args(), default_repeats=3)
    t_start = time.perf_counter()
    bl.print_header("vplnet simulated hand camera", args)
    import mujoco

    print(f"MuJoCo {mujoco.__version__}, MUJOCO_GL={os.environ.get('MUJOCO_GL')}\n")
    sections = {s.strip() for s in args.sections.split(",")}
    if "frames" in sections:
        bench_frames(args)
    if "generate" in sections:
        bench_generate(args)
    if "demo" in sections:
        bench_demo(args)
    if "conditions" in sections:
        bench_conditions(args)
    bl.print_footer(t_start)


if __name__ == "__main__":
    main()
