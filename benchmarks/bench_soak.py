"""Runs for days (issue 25): resident memory of the live loop over a long run.

A HandCameraClassifier (the paper's configuration, 12 / 8 / 20, raw windows) is trained on
the built-in synthetic set (130 gestures + 60 grasps, seed 0) and calibrated; the loop then
runs ``--frames`` frames (default one million) as fast as it goes: a source that cycles
through 400 windows of a second synthetic set (seed 1), each view held for 10 frames, with
rejection, 3-of-5 smoothing, the motion controller, a JSON-lines robot writing to
``os.devnull``, the **live view** on (a :class:`~vplnet.live.LiveView` served on a free
loopback port; every frame updates it) and the **recorder** on (a
:class:`~vplnet.live.McapRecorder`, PNG frames and the windows, split with
``max_bytes=--split-bytes`` into a rosbag2 folder in a temporary folder).  So that a million
frames (about 15 GB of recording) do not fill the disk, the benchmark deletes each finished
file of the recording as soon as the next one begins (the process's memory is what is
measured; ``--keep-files`` keeps them).

Resident memory (psutil's ``rss``, else ``/proc/self/statm``) is sampled every 1,000 frames
(from the loop's ``on_frame``); printed: the frame rate, the memory after the first 10,000
frames and at the end, the growth in between (goal <= 5 MB), the largest sample, and the
samples at each tenth of the run.

    python benchmarks/bench_soak.py [--frames N] [--split-bytes BYTES] [--no-view]
                                    [--no-recorder] [--keep-files]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from vplnet import HandCameraClassifier
from vplnet.data import Window, make_hand_camera_set
from vplnet.live import (
    Decider,
    FrameSource,
    JsonlRobot,
    LiveLoop,
    RECORDING_TOPICS,
    LiveView,
    McapRecorder,
    MotionController,
    calibrate,
)

HOLD = 10  # frames per shown view
WARM = 10_000  # growth is counted from here on
EVERY = 1_000  # frames between two memory samples


def _load():
    """The machine's load average (1, 5, 15 min), as a string."""
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"


def rss_bytes():
    """This process's resident memory (bytes)."""
    try:
        import psutil
    except ImportError:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    return psutil.Process().memory_info().rss


def chunk_index_bytes(n=5_000):
    """The memory the MCAP writer keeps per chunk until its file is finished (its chunk
    index, for the file's summary): bytes traced per chunk over ``n`` chunks, each with a
    message on each of the recording's topics, written to a stream that keeps nothing."""
    import gc
    import io
    import tracemalloc

    from mcap.writer import CompressionType, Writer

    class Null(io.RawIOBase):
        pos = 0

        def writable(self):
            return True

        def write(self, b):
            self.pos += len(b)
            return len(b)

        def tell(self):
            return self.pos

    w = Writer(Null(), compression=CompressionType.ZSTD)
    w.start(profile="ros2", library="bench_soak")
    schema = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
    channels = [w.register_channel(t, "cdr", schema) for t in RECORDING_TOPICS]

    def chunks(k):
        for i in range(k):
            for c in channels:
                w.add_message(c, log_time=i, data=b"x" * 64, publish_time=i)
            w.flush()

    chunks(100)
    gc.collect()
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    chunks(n)
    gc.collect()
    after = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    return (after - before) / n


class CycleSource(FrameSource):
    """``n`` frames cycling through ``images`` (each held ``HOLD`` frames), 30 frames/s
    stamps, delivered as fast as the loop takes them."""

    name = "cycled synthetic frames"

    def __init__(self, images, n):
        super().__init__()
        self.images, self.n = images, int(n)
        self._t = 0

    def _read(self):
        i = self.frames_read
        if i >= self.n:
            self.end_reason = f"{self.name}: {self.n} frames shown"
            return None
        self._t = int(i * 1e9 / 30)
        return self.images[(i // HOLD) % len(self.images)]

    def _timestamp(self):
        return self._t


class Pruner(threading.Thread):
    """Deletes every finished file of a split recording (all but the newest)."""

    def __init__(self, recorder):
        super().__init__(daemon=True, name="bench-pruner")
        self.recorder, self.stop, self.deleted = recorder, threading.Event(), 0

    def run(self):
        while not self.stop.wait(0.5):
            for p in list(self.recorder.files)[:-1]:
                if p.exists():
                    p.unlink()
                    self.deleted += 1


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--split-bytes", type=int, default=64 * 10**6)
    ap.add_argument("--no-view", action="store_true")
    ap.add_argument("--no-recorder", action="store_true")
    ap.add_argument("--keep-files", action="store_true")
    args = ap.parse_args()
    if args.frames <= WARM:
        ap.error(f"--frames {args.frames}: needs more than the {WARM:,} warm-up frames")

    train = make_hand_camera_set(130, 60, random_state=0)
    model = HandCameraClassifier(12, 8, 20, random_state=0).fit(train.X, train.targets)
    cal = calibrate(model, train.X, train.targets)
    shown = make_hand_camera_set(200, 200, random_state=1)
    images = [np.round(im * 255).astype(np.uint8) for im in shown.images]

    samples = []  # (frames, rss bytes)
    tenth = max(args.frames // 10, 1)

    def on_frame(loop, frame, d):
        n = loop.stats.frames
        if n % EVERY == 0:
            samples.append((n, rss_bytes()))
            if n % tenth == 0 or n == WARM:  # as it goes: a run cut short still tells
                s = time.perf_counter() - t0
                print(f"  ... {n:>9,} frames, {s:7.0f} s, {n / s:5.0f} frames/s, rss "
                      f"{samples[-1][1] / 1e6:7.1f} MB, load {_load()}", flush=True)
        return False

    tmp = tempfile.TemporaryDirectory(prefix="bench_soak_")
    recorder = pruner = view = None
    if not args.no_recorder:
        recorder = McapRecorder(Path(tmp.name) / "soak", max_bytes=args.split_bytes,
                                min_free_bytes=2 * 10**9)
        if not args.keep_files:
            pruner = Pruner(recorder)
    print(f"# bench_soak: {args.frames:,} frames of {images[0].shape[1]} x "
          f"{images[0].shape[0]}, as fast as possible; view "
          f"{'off' if args.no_view else 'on'}, recorder "
          f"{'off' if recorder is None else f'on (PNG, split at {args.split_bytes:,} B)'}; "
          f"{os.cpu_count()} CPUs, load average {_load()}", flush=True)
    dec = Decider(model, calibration=cal, k=3, n=5, deadman_s=5.0)
    t0 = time.perf_counter()
    with open(os.devnull, "w") as sink, JsonlRobot(stream=sink) as robot:
        if not args.no_view:
            view = LiveView(0, "127.0.0.1")
            view.__enter__()
        try:
            loop = LiveLoop(Window(), CycleSource(images, args.frames), robot, dec,
                            MotionController(), view=view, recorder=recorder,
                            on_frame=on_frame)
            if recorder is None:
                stats = loop.run()
            else:
                with recorder:
                    if pruner is not None:
                        pruner.start()
                    stats = loop.run()
        finally:
            if view is not None:
                view.close()
            if pruner is not None:
                pruner.stop.set()
    wall = time.perf_counter() - t0
    samples.append((stats.frames, rss_bytes()))
    base = next(r for n, r in samples if n >= WARM)
    end = samples[-1][1]
    peak = max(r for n, r in samples if n >= WARM)
    print(f"frames {stats.frames:,} in {wall:.0f} s ({stats.frames / wall:.0f} frames/s); "
          f"median latency {stats.latency_ms('total'):.2f} ms, p90 "
          f"{stats.latency_ms('total', 90):.2f} ms; load average {_load()}")
    if recorder is not None:
        print(f"recorder: {sum(recorder.messages.values()):,} messages in "
              f"{len(recorder.files)} files"
              + (f" ({pruner.deleted} finished files deleted as it went)" if pruner else "")
              + f"; stalls {recorder.stalls} ({recorder.stalled_s:.1f} s)"
              + (f"; {recorder.stopped}" if recorder.stopped else ""))
    print(f"resident memory: {samples[0][1] / 1e6:.1f} MB at {samples[0][0]:,} frames, "
          f"{base / 1e6:.1f} MB at {WARM:,}, {end / 1e6:.1f} MB at the end; "
          f"growth after the first {WARM:,} frames: {(end - base) / 1e6:+.2f} MB "
          f"({(end - base) / max(stats.frames - WARM, 1):.1f} bytes per frame; goal <= 5 MB); "
          f"largest sample after them {peak / 1e6:.1f} MB ({(peak - base) / 1e6:+.2f} MB)")
    marks = sorted({min(range(len(samples)), key=lambda i: abs(samples[i][0] - k))
                    for k in np.linspace(WARM, stats.frames, 11)})
    print("  frames   rss MB")
    for i in marks:
        print(f"  {samples[i][0]:>9,}  {samples[i][1] / 1e6:8.1f}")
    if recorder is not None:
        print(f"the MCAP writer keeps {chunk_index_bytes():.0f} bytes per chunk written "
              f"(its chunk index) until the file is finished: {len(RECORDING_TOPICS)} "
              "topics, tracemalloc over 5,000 chunks")
    tmp.cleanup()


if __name__ == "__main__":
    main()
