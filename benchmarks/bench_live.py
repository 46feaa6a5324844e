"""Frame-to-command latency of the live loop at 640 x 480, and its frame rate.

A HandCameraClassifier -- the paper's configuration (12, 8, 20, raw windows) and the
recommended one (HOG features, soft cells; ``--preset``) -- is trained on the built-in
synthetic set (130 gestures +
60 grasps) seen through 640 x 480 RGB frames (each window stretched to the frame, then cut
back by ``Window(fit="stretch")``, the preprocessing stored in a model file), calibrated
out-of-fold; the loop then runs over ``--frames`` frames of a second synthetic set (seed 1),
each view held for 10 frames, with rejection, 3-of-5 smoothing, the motion controller and a
JSON-lines robot writing to ``os.devnull``.  Figures per frame, from the moment the loop
received the frame (``time.perf_counter_ns``):

* preprocessing: ``Window.apply`` (grey conversion, crop, BOX resampling to 81 x 59);
* classification: ``recognise`` + distance and reconstruction error (rejection) +
  smoothing;
* command: the controller and the robot call;
* total; goal: median <= 5 ms on 2 cores.

The frame rate is frames over the wall time of the whole loop (the source is in memory, so
it is the loop's own rate); a second run adds the centring search on every 5th frame.

    python benchmarks/bench_live.py [--frames N] [--quick] [--preset paper recommended]
"""

from __future__ import annotations

import argparse
import os

import numpy as np
from PIL import Image

from vplnet import make_classifier
from vplnet.data import Window, make_hand_camera_set
from vplnet.live import (ArraySource, CentringSearch, Decider, JsonlRobot, LiveLoop,
                         MotionController, calibrate)

W, H = 640, 480
HOLD = 10  # frames per shown view (a third of a second at 30 frames/s)


def frames_of(images):
    out = []
    for img in images:
        grey = Image.fromarray(np.round(img * 255).astype(np.uint8)).resize(
            (W, H), Image.Resampling.BILINEAR)
        rgb = np.repeat(np.asarray(grey)[:, :, None], 3, axis=2)
        rgb[:, :, 0] = np.clip(rgb[:, :, 0].astype(int) + 6, 0, 255)  # a colour cast
        out.append(np.ascontiguousarray(rgb))
    return out


def run(model, window, cal, frames, *, centring):
    dec = Decider(model, calibration=cal, k=3, n=5, deadman_s=5.0)
    with open(os.devnull, "w") as sink, JsonlRobot(stream=sink) as robot:
        loop = LiveLoop(window, ArraySource(frames), robot, dec, MotionController(),
                        centring=CentringSearch(model, window) if centring else None,
                        centring_every=5)
        return loop.run()


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=600)
    p.add_argument("--quick", action="store_true", help="120 frames")
    p.add_argument("--preset", nargs="+", default=["paper", "recommended"],
                   choices=("paper", "recommended"), help="the models timed (default: both)")
    args = p.parse_args()
    for preset in args.preset:
        bench(args, preset)


def bench(args, preset):
    n = 120 if args.quick else args.frames
    window = Window(fit="stretch")
    train = make_hand_camera_set(130, 60, random_state=0)
    X = window.apply_many(frames_of(train.images))
    model = make_classifier(preset, random_state=0).fit(X, train.targets)
    cal = calibrate(model, X, train.targets)
    test = make_hand_camera_set(60, 30, random_state=1)
    base = frames_of(test.images)
    frames = [base[(i // HOLD) % len(base)] for i in range(n)]  # each view held HOLD frames
    run(model, window, cal, frames[:20], centring=False)  # compile and warm up
    print(f"\n# preset {preset}: vplnet live loop, {n} frames of {W} x {H} RGB uint8, "
          f"{os.cpu_count()} cores")
    for centring in (False, True):
        s = run(model, window, cal, frames, centring=centring)
        print(f"\n{'with centring every 5th frame' if centring else 'plain loop'}: "
              f"{s.fps:.0f} frames/s ({s.frames} frames, {s.rejected} rejected, "
              f"{s.motion_commands} motion commands)")
        print(f"  {'stage':<15}{'median ms':>10}{'p90 ms':>10}")
        for stage in ("preprocess", "classify", "command", "total"):
            print(f"  {stage:<15}{s.latency_ms(stage):>10.3f}{s.latency_ms(stage, 90):>10.3f}")
        if not centring:
            med = s.latency_ms("total")
            print(f"  goal: median total <= 5 ms: {'met' if med <= 5 else 'not met'} "
                  f"({med:.2f} ms)")


if __name__ == "__main__":
    main()
