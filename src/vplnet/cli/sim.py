"""``vplnet sim generate``: a labelled image set from the simulated hand camera (MuJoCo)."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from vplnet.cli._common import PROG, RunError, UsageError, counted, refuse_input_overlap
from vplnet.cli._types import count, frame_size, n_jobs, seed
from vplnet.sim import SimUnavailable, generate_set, parse_conditions

SIM_INSTALL = 'pip install "vplnet[sim]"'


def add(subparsers) -> None:
    p = subparsers.add_parser(
        "sim", help="the simulated hand camera (MuJoCo): generate labelled image sets",
        description="The paper's setup in a physics simulator (needs the extra: "
                    f"{SIM_INSTALL}).")
    sub = p.add_subparsers(title="commands", dest="sim_command", metavar="COMMAND",
                           required=True)
    g = sub.add_parser(
        "generate", help="render gestures and simulate grasps into an image set",
        description=(
            "Render the instructor's hand gestures under the open robot hand and simulate "
            "grasps of the five parts (stability: the paper's label, judged from how the "
            "fingers sit on the part when the picture is taken; outcome: what lifting and "
            "shaking did); write images/, labels.csv (file, gesture, object, stability, "
            "outcome, group), scene.jsonl (every image's parameters) and meta.json.  "
            "The same seed gives the same set."))
    g.add_argument("--out", required=True, metavar="DIR", help="the folder to create")
    g.add_argument("--gestures", type=count, default=130, metavar="N",
                   help="gesture images, 0 or >= 6 (default: 130)")
    g.add_argument("--grasps", type=count, default=60, metavar="N",
                   help="grasp images, 0 or >= 5 (default: 60)")
    g.add_argument("--seed", type=seed, default=0, metavar="S", help="seed (default: 0)")
    g.add_argument("--size", type=frame_size, default=(162, 118), metavar="WxH",
                   help="image size in pixels (default: 162x118)")
    g.add_argument("--conditions", default="paper", metavar="SPEC",
                   help="background and lighting: a preset (paper, dark-table, "
                        "bright-table, checker, grain, dim, one-light, spot, shadows) "
                        "and/or key=value,... (table, texture, light, lights, spot, "
                        "shadows, jitter); default: paper")
    g.add_argument("--overwrite", action="store_true",
                   help="replace DIR if it exists and is not empty")
    g.add_argument("--n-jobs", type=n_jobs, default=1, metavar="N",
                   help="worker processes, -1 for all cores; the files do not depend on "
                        "it.  Each worker starts its own Python and OpenGL context (a few "
                        "seconds), so more than one pays off only for large sets on more "
                        "than two cores (default: 1)")
    g.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)


def progress_printer(label, quiet=False):
    """A ``progress(done, total)`` that prints a line every 10 % to stderr."""
    state = {"next": 0, "t0": time.perf_counter()}

    def progress(done, total):
        if quiet:
            return
        pct = 100 * done // total
        if pct >= state["next"] or done == total:
            rate = done / max(time.perf_counter() - state["t0"], 1e-9)
            print(f"{PROG} {label}: {done}/{total} images ({pct} %, {rate:.1f} frames/s)",
                  file=sys.stderr, flush=True)
            state["next"] = pct + 10

    return progress


def run(args) -> int:
    if args.gestures and args.gestures < 6:
        raise UsageError(f"--gestures {args.gestures}: give 0 or at least 6 (one per class)")
    if args.grasps and args.grasps < 5:
        raise UsageError(f"--grasps {args.grasps}: give 0 or at least 5 (one per object)")
    if args.gestures + args.grasps == 0:
        raise UsageError("--gestures 0 --grasps 0: the set would be empty")
    try:
        conditions = parse_conditions(args.conditions)
    except ValueError as exc:
        raise UsageError(f"--conditions {args.conditions!r}: {exc}") from None
    out = Path(args.out)
    # the folder is replaced whole: never the current folder or one around it
    refuse_input_overlap("--out", out, [("the current folder", os.getcwd())])
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    if _not_empty(out) and not args.overwrite:
        raise UsageError(f"--out {out}: folder is not empty; choose another or add "
                         "--overwrite")
    try:
        meta = generate_set(out, args.gestures, args.grasps, seed=args.seed, size=args.size,
                            conditions=conditions, overwrite=args.overwrite,
                            n_jobs=args.n_jobs,
                            progress=progress_printer("sim generate", args.quiet))
    except SimUnavailable as exc:
        raise RunError(str(exc)) from None
    except ValueError:  # the folder filled meanwhile (the options were checked above)
        if _not_empty(out) and not args.overwrite:
            raise UsageError(f"--out {out}: folder is not empty; choose another or add "
                             "--overwrite") from None
        raise
    except PermissionError as exc:
        raise RunError(f"--out {out}: cannot write there ({exc.strerror})") from None
    except OSError as exc:
        raise RunError(f"--out {out}: {exc}") from None
    counts = meta["counts"]
    n = meta["n_gestures"] + meta["n_grasps"]
    print(f"wrote {counted(n, 'image')} of {args.size[0]} x {args.size[1]} pixels to {out} "
          f"(labels.csv, scene.jsonl, meta.json)")
    for task in ("gesture", "object", "stability", "outcome"):
        if counts.get(task):
            print(f"  {task}: " + ", ".join(f"{k} {v}" for k, v in counts[task].items()))
    print(f"  {meta['seconds']:.1f} s, {meta['frames_per_second']:.1f} frames/s "
          f"({counted(meta['n_jobs'], 'worker')}); seed {args.seed}")
    return 0


def _not_empty(folder):
    return folder.is_dir() and any(folder.iterdir())
