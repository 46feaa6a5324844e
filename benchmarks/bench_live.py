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

``--ros`` (with the first preset) times, in the same process and on the same frames, the
loop against the same run through the ROS image source and with the MCAP recorder on:

* **in memory**: the frames from an ``ArraySource`` (the baseline);
* **ROS image source**: a publisher thread sends the frames as 640 x 480
  ``sensor_msgs/CompressedImage`` JPEG (quality 90, base64 in rosbridge JSON, stamped when
  published) at 30 frames/s through the loopback rosbridge peer of the tests
  (``tests/live/rosbridge_server.py``, a real WebSocket server) to a
  :class:`~vplnet.live.RosImageSource`; *publish -> command* is the frame's age when the
  loop took it (transport, JPEG decoding, waiting for the loop) plus the loop's own
  frame-to-command latency;
* **in memory, 30 frames/s**: the same frames from memory, each handed over when a 30
  frames/s camera would (the paced baseline of the rows below);
* **ROS image source + recorder**: the ROS run with a :class:`~vplnet.live.McapRecorder`
  on (PNG frames): the whole robot-side set-up;
* **recorder on, 30 frames/s**: the paced in-memory run with the recorder (PNG);
* **recorder on, as fast as possible**: the unpaced in-memory run with the recorder (PNG
  frames, the default, and JPEG 90): the loop hands each frame over after its command has
  left and the recorder's writer thread encodes and writes it, so this is the recorder's
  throughput, and what its thread costs the loop when they share two cores flat out.

    python benchmarks/bench_live.py [--frames N] [--quick] [--preset paper recommended] [--ros]
"""

from __future__ import annotations

import argparse
import base64
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from PIL import Image

from vplnet import make_classifier
from vplnet.data import Window, encode_compressed_image, make_hand_camera_set
from vplnet.live import (
    ArraySource,
    CentringSearch,
    Decider,
    JsonlRobot,
    LiveLoop,
    McapRecorder,
    MotionController,
    RosImageSource,
    calibrate,
)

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


def run(model, window, cal, frames, *, centring, source=None, recorder=None):
    dec = Decider(model, calibration=cal, k=3, n=5, deadman_s=5.0)
    with open(os.devnull, "w") as sink, JsonlRobot(stream=sink) as robot:
        loop = LiveLoop(window, ArraySource(frames) if source is None else source, robot, dec,
                        MotionController(),
                        centring=CentringSearch(model, window) if centring else None,
                        centring_every=5, recorder=recorder)
        if recorder is None:
            return loop.run()
        with recorder:
            return loop.run()


class _Paced(ArraySource):
    """Frames from memory, each handed over when a camera at ``fps`` would."""

    def __init__(self, frames, fps=30.0):
        super().__init__(frames, name=f"recorded frames at {fps:g} frames/s")
        self.period = 1.0 / fps
        self._t_next = None

    def _read(self):
        now = time.perf_counter()
        if self._t_next is None:
            self._t_next = now
        time.sleep(max(0.0, self._t_next - now))
        self._t_next += self.period
        return super()._read()


def _med(values):
    return float(np.median(values)) / 1e6 if len(values) else float("nan")


def bench_ros(model, window, cal, frames):
    """The same frames in memory, through the ROS image source, and with the recorder."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "live"))
    from rosbridge_server import RosbridgeServer

    n = len(frames)
    print(f"\n# the ROS image source and the MCAP recorder against the in-memory loop "
          f"({n} frames of {W} x {H}; same process, same frames)")
    rows = [("in memory (baseline)", run(model, window, cal, frames, centring=False), None)]
    jpegs = [encode_compressed_image(f, format="jpeg", quality=90)["data"] for f in frames]
    print(f"  JPEG frames: {np.mean([len(j) for j in jpegs]) / 1024:.0f} KiB on average")
    rows.append(("in memory, 30 frames/s", run(model, window, cal, frames, centring=False,
                                               source=_Paced(frames)), None))
    tmp = tempfile.TemporaryDirectory()
    for recording in (False, True):
        rec = McapRecorder(Path(tmp.name) / "ros.mcap") if recording else None
        s, src = _ros_run(model, window, cal, frames, jpegs, RosbridgeServer, rec)
        rows.append(("ROS image source" + (" + recorder" if recording else "")
                     + ", 30 frames/s", s, src))
    with tmp:
        rec = McapRecorder(Path(tmp.name) / "paced.mcap")
        s = run(model, window, cal, frames, centring=False, source=_Paced(frames), recorder=rec)
        rows.append(("recorder on, 30 frames/s (PNG)", s, None))
        for fmt in ("png", "jpeg"):
            rec = McapRecorder(Path(tmp.name) / f"run-{fmt}.mcap", image_format=fmt)
            s = run(model, window, cal, frames, centring=False, recorder=rec)
            size = (Path(tmp.name) / f"run-{fmt}.mcap").stat().st_size
            rows.append((f"recorder, flat out ({fmt.upper()}, {size / 2**20:.0f} MiB)", s,
                         None))
    flat, paced = rows[0][1].latency_ms("total"), rows[1][1].latency_ms("total")
    print(f"  {'run':<40}{'frames':>7}{'fps':>6}{'loop ms':>9}{'ratio':>7}{'age ms':>8}"
          f"{'pub->cmd ms':>12}{'dropped':>8}")
    for name, s, src in rows:
        lat = s.latency_ms("total")
        base = flat if "flat out" in name or name.startswith("in memory (") else paced
        age = s.frame_age_ms() if s.frame_age_ns else float("nan")
        if s.frame_age_ns:
            p2c = _med([a + t for a, t in zip(s.frame_age_ns, s.latency_ns["total"])])
        else:
            p2c = float("nan")
        print(f"  {name:<40}{s.frames:>7}{s.fps:>6.0f}{lat:>9.3f}{lat / base:>7.2f}"
              f"{age:>8.2f}{p2c:>12.2f}{s.source_dropped:>8}")
    print("  loop ms: the loop's frame-to-command latency (median); ratio: to the in-memory "
          "run at the same pace (flat out, or 30 frames/s: a loop that waits for its frames "
          "runs each slower, from cold caches); age: now - the frame's stamp when the loop "
          "took it; pub->cmd: age + loop latency")


def _ros_run(model, window, cal, frames, jpegs, server, recorder):
    """The loop on the frames published as JPEG at 30 frames/s through the loopback
    rosbridge peer; returns its stats and the source."""
    topic = "/hand/image/compressed"
    with server() as srv:
        src = RosImageSource(srv.url, topic, frame_timeout=2.0)
        done = threading.Event()

        def camera():
            while not srv.subscriptions.get(topic):
                time.sleep(0.01)
            t_next = time.perf_counter()
            for data in jpegs:
                sec, nsec = divmod(time.time_ns(), 1_000_000_000)
                srv.publish(topic, {"header": {"stamp": {"sec": sec, "nanosec": nsec},
                                               "frame_id": "hand"}, "format": "jpeg",
                                    "data": base64.b64encode(data).decode("ascii")})
                t_next += 1 / 30
                time.sleep(max(0.0, t_next - time.perf_counter()))
            done.set()

        threading.Thread(target=camera, daemon=True).start()
        return run(model, window, cal, frames, centring=False, source=_Until(src, done),
                   recorder=recorder), src


class _Until:
    """A source that ends once the publisher has sent everything and the last frame is
    taken (instead of failing on the frame timeout)."""

    def __init__(self, src, done):
        self.src, self.done = src, done
        self.name = src.name
        self.end_reason = None

    @property
    def dropped(self):
        return self.src.dropped

    def __enter__(self):
        self.src.__enter__()
        return self

    def __exit__(self, *exc):
        return self.src.__exit__(*exc)

    def __iter__(self):
        it = iter(self.src)
        while True:
            if self.done.is_set() and self.src._pending is None:
                self.end_reason = "the publisher finished"
                return
            try:
                yield next(it)
            except TimeoutError:
                return


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=600)
    p.add_argument("--quick", action="store_true", help="120 frames")
    p.add_argument("--preset", nargs="+", default=["paper", "recommended"],
                   choices=("paper", "recommended"), help="the models timed (default: both)")
    p.add_argument("--ros", action="store_true",
                   help="also time the ROS image source and the MCAP recorder (first preset)")
    args = p.parse_args()
    for i, preset in enumerate(args.preset):
        bench(args, preset, ros=args.ros and i == 0)


def bench(args, preset, ros=False):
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
    if ros:
        bench_ros(model, window, cal, frames)


if __name__ == "__main__":
    main()
