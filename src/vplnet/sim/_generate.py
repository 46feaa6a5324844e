"""Generate a labelled hand-camera image set from the simulated scene.

Layout of the output folder (the project's labelled-set format, readable with
:func:`vplnet.data.load_image_set`)::

    labels.csv      file,gesture,object,stability,outcome,group
    scene.jsonl     one JSON object per image: its parameters (pose, offsets, outcome, ...)
    meta.json       generator version, seed, sizes, conditions, label counts, timing
    images/g0000_left.png ... images/o0000_cube.png ...

``stability`` is the paper's label, judged from the grasp's configuration when the picture is
taken (:mod:`vplnet.sim._configuration`); ``outcome`` is the physical outcome of lifting and
shaking (:mod:`vplnet.sim._grasp`).  :func:`vplnet.data.load_image_set` reads ``stability``
and ignores ``outcome`` unless asked for it: ``columns={"stability": "outcome"}``.

Determinism: image ``i`` of each domain is drawn from its own generator,
``SeedSequence(seed).spawn(2)[domain].spawn(n)[i]``, so it does not depend on the other images,
on the order or on the number of worker processes, and a smaller set with the same seed is
a prefix of a larger one in each domain.  The same seed gives identical files with the same
MuJoCo build and OpenGL renderer (checked byte for byte in the tests); physics and
rasterisation are floating point, so another CPU or GL driver may differ in the last bit of
a pose and, rarely, in a grasp's outcome.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing as mp
import numbers
import os
import shutil
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
from PIL import Image

from vplnet.sim._grasp import draw_grasp, run_grasp
from vplnet.sim._hand_camera import HandCameraScene
from vplnet.sim._human import GESTURES
from vplnet.sim._objects import OBJECTS
from vplnet.sim._render import import_mujoco
from vplnet.sim._scene import parse_conditions

__all__ = ["GENERATOR_VERSION", "generate_set", "plan"]

#: bumped whenever the scene, the episode or the sampling changes (keys the demo's cache)
GENERATOR_VERSION = "4"  # 4: the configuration label (stability) and the outcome column

N_INSTRUCTORS = 5
N_SESSIONS = 4


def check_count(name, value, minimum):
    """``value`` as an int when it is 0 or an integer >= ``minimum``, else ValueError naming
    the parameter ``name``."""
    if (isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0
            or (0 < value < minimum)):
        raise ValueError(f"{name}={value!r} should be 0 or an integer >= {minimum}")
    return int(value)


def check_size(size):
    """``size`` as ``(width, height)`` of ints in [32, 1024], else ValueError."""
    if (not isinstance(size, (tuple, list)) or len(size) != 2
            or any(isinstance(v, bool) or not isinstance(v, numbers.Integral) for v in size)
            or not all(32 <= v <= 1024 for v in size)):
        raise ValueError(f"size={size!r} should be (width, height), integers in [32, 1024]")
    return int(size[0]), int(size[1])


def plan(n_gestures, n_grasps, seed):
    """The images to make: a list of (kind, index, class, group, SeedSequence)."""

    g_ss, o_ss = np.random.SeedSequence(seed).spawn(2)
    items = []
    for i, ss in enumerate(g_ss.spawn(n_gestures) if n_gestures else []):
        instructor = (i // len(GESTURES)) % N_INSTRUCTORS
        items.append(("gesture", i, GESTURES[i % len(GESTURES)], f"instructor{instructor}",
                      ss))
    names = list(OBJECTS)
    for j, ss in enumerate(o_ss.spawn(n_grasps) if n_grasps else []):
        session = (j // len(names)) % N_SESSIONS
        items.append(("grasp", j, names[j % len(names)], f"session{session}", ss))
    return items


# -- the worker: one scene, many images ----------------------------------------------------

_SCENE = None


def _init_worker(size, conditions):
    global _SCENE

    _SCENE = HandCameraScene(width=size[0], height=size[1], conditions=conditions)


def _make_one(item, folder):
    """Render (and for grasps simulate) one image; write its PNG; return its rows."""

    kind, i, cls, group, ss = item
    rng = np.random.default_rng(ss)
    scene = _SCENE
    if kind == "gesture":
        scene.reset()
        lights = scene.jitter_lights(rng)
        instructor = int(group.removeprefix("instructor"))
        pose = scene.show_gesture(cls, rng, instructor=instructor)
        image = scene.render()
        name = f"images/g{i:04d}_{cls}.png"
        row = [name, cls, "", "", "", group]
        params = {"file": name, "kind": kind, "gesture": cls, "group": group,
                  "lights": lights, **{k: v for k, v in pose.items() if k != "gesture"}}
    else:
        grasp = draw_grasp(cls, rng)
        lights = [float(v) for v in np.clip(
            1.0 + rng.normal(0.0, scene.conditions.jitter, size=scene.model.nlight), 0.5, 1.5)]
        outcome = run_grasp(scene, grasp, light_factors=lights)
        image = outcome.image
        name = f"images/o{i:04d}_{cls}.png"
        row = [name, "", cls, outcome.configuration, outcome.label, group]
        params = {"file": name, "kind": kind, "object": cls,
                  "stability": outcome.configuration, "outcome": outcome.label,
                  "group": group, "lights": lights, **grasp,
                  "grips": list(outcome.grips), "grip_reasons": list(outcome.grip_reasons),
                  "slip_mm": outcome.slip_mm, "tilt_deg": outcome.tilt_deg,
                  "final_height": outcome.height, "contacts": outcome.contacts}
    Image.fromarray(image).save(Path(folder) / name)
    return row, params


def _make_many(items, folder):
    return [_make_one(it, folder) for it in items]


# -- the public entry point -------------------------------------------------------------------


def generate_set(out, n_gestures=130, n_grasps=60, *, seed=0, size=(162, 118),
                 conditions=None, overwrite=False, n_jobs=1, progress=None):
    """Generate a simulated hand-camera image set into the folder ``out``.

    Parameters
    ----------
    out : str or path
        The folder to create.  An existing non-empty folder is refused unless
        ``overwrite=True``; the set is built in a temporary folder next to it and renamed
        into place, so ``out`` is never half-written.
    n_gestures : int, default 130
        Gesture images, 0 or >= 6; image ``i`` shows ``GESTURES[i % 6]`` by instructor
        ``(i // 6) % 5`` (the group).
    n_grasps : int, default 60
        Grasp images, 0 or >= 5; grasp ``j`` is of ``OBJECTS[j % 5]`` in session
        ``(j // 5) % 4`` (the group); the ``stability`` label is the paper's, judged from
        the grasp's configuration at the picture, the ``outcome`` column the physical
        outcome of lifting and shaking.
    seed : int, default 0
    size : (int, int), default (162, 118)
        Image width and height in pixels.
    conditions : Conditions or str, optional
        Background and lighting (see :func:`vplnet.sim.parse_conditions`).
    overwrite : bool, default False
    n_jobs : int, default 1
        Worker processes (each with its own scene and renderer); the files do not depend
        on it.  The workers are *spawned*, so a script that calls this with ``n_jobs > 1``
        needs the usual ``if __name__ == "__main__":`` guard.
    progress : callable, optional
        Called as ``progress(done, total)`` after each image.

    Returns
    -------
    dict
        The contents of ``meta.json``: counts per class, seconds, frames per second, ...

    Raises
    ------
    ValueError
        Bad counts, size, conditions, or a non-empty ``out`` without ``overwrite``.
    OSError
        ``out``'s parent cannot be written.
    vplnet.sim.SimUnavailable
        MuJoCo or an OpenGL context is missing (the message says what to install).
    """

    n_gestures = check_count("n_gestures", n_gestures, 6)
    n_grasps = check_count("n_grasps", n_grasps, 5)
    if n_gestures + n_grasps == 0:
        raise ValueError("n_gestures=0 and n_grasps=0: the set would be empty")
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or not 0 <= seed < 2**32:
        raise ValueError(f"seed={seed!r} should be an integer in [0, 2**32)")
    size = check_size(size)
    conditions = parse_conditions(conditions)
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, numbers.Integral) or n_jobs == 0 \
            or n_jobs < -1:
        raise ValueError(f"n_jobs={n_jobs!r} should be a positive integer or -1")
    n_jobs = os.cpu_count() or 1 if n_jobs == -1 else int(n_jobs)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise ValueError(f"{out}: folder is not empty; choose another or pass "
                         "overwrite=True")
    parent = out.resolve().parent
    if not parent.is_dir():
        parent.mkdir(parents=True)
    mujoco = import_mujoco()

    items = plan(n_gestures, n_grasps, seed)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=parent))
    try:
        (tmp / "images").mkdir()
        t0 = time.perf_counter()
        results = _run(items, tmp, size, conditions, n_jobs, progress)
        seconds = time.perf_counter() - t0
        _write_tables(tmp, results)
        counts = {"gesture": {}, "object": {}, "stability": {}, "outcome": {}}
        for row, _ in results:
            for key, value in zip(("gesture", "object", "stability", "outcome"), row[1:5]):
                if value:
                    counts[key][value] = counts[key].get(value, 0) + 1
        per_object = {"stability": {}, "outcome": {}}
        for row, _ in results:
            if row[2]:
                for key, value in (("stability", row[3]), ("outcome", row[4])):
                    per_object[key].setdefault(row[2], {}).setdefault(value, 0)
                    per_object[key][row[2]][value] += 1
        meta = {"generator": "vplnet.sim", "generator_version": GENERATOR_VERSION,
                "seed": int(seed), "n_gestures": n_gestures, "n_grasps": n_grasps,
                "size": list(size), "conditions": conditions.to_dict(),
                "mujoco": mujoco.__version__, "counts": counts,
                "stability_per_object": per_object["stability"],
                "outcome_per_object": per_object["outcome"], "seconds": round(seconds, 3),
                "frames_per_second": round(len(items) / seconds, 2) if seconds else None,
                "n_jobs": n_jobs}
        # timing varies from run to run: keep it out of meta.json so files are reproducible
        stable_meta = {k: v for k, v in meta.items()
                       if k not in ("seconds", "frames_per_second", "n_jobs")}
        (tmp / "meta.json").write_text(json.dumps(stable_meta, indent=1, sort_keys=True) + "\n",
                                       encoding="utf-8")
        _replace(tmp, out, overwrite)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return meta


def _run(items, folder, size, conditions, n_jobs, progress):
    total = len(items)
    if n_jobs <= 1 or total < 8:
        _init_worker(size, conditions)
        try:
            results = []
            for k, it in enumerate(items):
                results.append(_make_one(it, folder))
                if progress is not None:
                    progress(k + 1, total)
            return results
        finally:
            global _SCENE
            if _SCENE is not None:
                _SCENE.close()
                _SCENE = None

    # small chunks interleaved over the workers, so the slow grasps spread evenly
    chunks = [items[k:k + 4] for k in range(0, total, 4)]
    ctx = mp.get_context("spawn")  # a fresh process: its own OpenGL context
    results = [None] * len(chunks)
    done = 0
    with ProcessPoolExecutor(max_workers=min(n_jobs, len(chunks)), mp_context=ctx,
                             initializer=_init_worker,
                             initargs=(size, conditions)) as pool:
        futures = {pool.submit(_make_many, c, str(folder)): k for k, c in enumerate(chunks)}

        for f in as_completed(futures):
            results[futures[f]] = f.result()
            done += len(chunks[futures[f]])
            if progress is not None:
                progress(done, total)
    return [r for chunk in results for r in chunk]


def _write_tables(folder, results):
    with open(folder / "labels.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["file", "gesture", "object", "stability", "outcome", "group"])
        for row, _ in results:
            w.writerow(row)
    with open(folder / "scene.jsonl", "w", encoding="utf-8") as fh:
        for _, params in results:
            fh.write(json.dumps(_rounded(params), sort_keys=True) + "\n")


def _rounded(v):
    if isinstance(v, float):
        return round(v, 6) if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _rounded(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_rounded(x) for x in v]
    return v


def _replace(tmp, out, overwrite):
    """Move the finished folder ``tmp`` to ``out`` (replacing an old one with overwrite)."""
    if out.is_dir():
        if any(out.iterdir()) and not overwrite:  # appeared meanwhile
            raise ValueError(f"{out}: folder is not empty; choose another or pass "
                             "overwrite=True")
        old = out.with_name(f".{out.name}.old-{os.getpid()}")
        os.replace(out, old)
        try:
            os.replace(tmp, out)
        except BaseException:
            os.replace(old, out)
            raise
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, out)
