"""The live loop's clock and its statistics: :class:`SystemClock`, what the dead-man
watchdog waits on (a test's fake clock replaces it), and :class:`LoopStats`, the figures of
a run (frames, rejections, commands, latencies per stage, frame ages)."""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

__all__ = ["STAGES", "LoopStats", "SystemClock"]

STAGES = ("preprocess", "classify", "command", "total")


class SystemClock:
    """The real clock of the loop's dead-man watchdog: what :class:`LiveLoop` asks of a
    ``clock``.

    A replacement (a test's fake clock, which moves only when told) has the same two
    methods, and must be safe to call from the watchdog thread.
    """

    def monotonic_ns(self):
        """Now, in ns, on a clock that never goes back (``time.monotonic_ns``)."""
        return time.monotonic_ns()

    def wait(self, event, timeout):
        """Wait until ``event`` (a :class:`threading.Event`) is set or ``timeout`` seconds
        have passed; return whether it is set (``event.wait(timeout)``)."""
        return event.wait(timeout)


@dataclass
class LoopStats:
    """What a run of the loop did.

    Attributes
    ----------
    frames, processed, malformed, rejected : int
        Frames seen; recognised or rejected by the model; skipped as malformed; rejected
        (low margin or far from the training data).
    motion_commands, stops : int
        Moving twists and stops sent (dropped ones included), by the loop and -- once the
        caller has counted it with :meth:`count_exit_stop` -- the stop the robot sends as
        it closes, so that ``stops`` is what the robot was sent.
    dropped : int
        Commands the robot dropped (link down).
    grasps, regrasps, outcome : int, int, str or None
        Grasp attempts, re-grasps, and ``"accept"`` / ``"abort"`` of the last judgement.
    stabilities, objects : list of str
        The judged stability and object of every grasp attempt, in order.
    end_reason : str
    interrupted : bool
        Ended by Ctrl-C or a signal.
    signal : str or None
        The signal that ended the run (``"SIGINT"``, ``"SIGTERM"``, ``"SIGHUP"``), if any.
    latency_ns : dict of str to list of int
        Per processed frame, per stage (``preprocess``, ``classify``, ``command``, ``total``).
    wall_s : float
    gestures_commanded : Counter of str
        Frames on which each gesture moved the robot.
    frame_age_ns : list of int
        Per frame of a source with live stamps (a ROS topic): its age when the loop took
        it (now minus its stamp).
    source_dropped : int
        Frames the source replaced by a newer one before the loop took them.
    swaps : int
        Models swapped in while running (teaching: :meth:`LiveLoop.swap_model`).
    """

    frames: int = 0
    processed: int = 0
    malformed: int = 0
    rejected: int = 0
    motion_commands: int = 0
    stops: int = 0
    dropped: int = 0
    grasps: int = 0
    regrasps: int = 0
    outcome: str | None = None
    stabilities: list = field(default_factory=list)
    objects: list = field(default_factory=list)
    end_reason: str = ""
    interrupted: bool = False
    signal: str | None = None
    latency_ns: dict = field(default_factory=lambda: {s: [] for s in STAGES})
    wall_s: float = 0.0
    gestures_commanded: Counter = field(default_factory=Counter)
    frame_age_ns: list = field(default_factory=list)
    source_dropped: int = 0
    swaps: int = 0

    @property
    def fps(self):
        return self.frames / self.wall_s if self.wall_s > 0 else float("nan")

    def latency_ms(self, stage="total", q=50):
        v = self.latency_ns[stage]
        return float(np.percentile(v, q)) / 1e6 if v else float("nan")

    def frame_age_ms(self, q=50):
        """The ``q``-th percentile of the frames' ages (ms; NaN without live stamps)."""
        v = self.frame_age_ns
        return float(np.percentile(v, q)) / 1e6 if v else float("nan")

    def to_dict(self):
        """Every figure as plain JSON-able values (what ``vplnet live --stats-json`` writes).

        The per-frame latencies are summarised per stage: ``latency_ms_median`` and
        ``latency_ms_p90`` (ms; NaN for a stage without frames), the frames' ages as
        ``frame_age_ms_median`` and ``frame_age_ms_p90``; ``fps`` is added.

        Returns
        -------
        dict
            ``frames``, ``processed``, ``malformed``, ``rejected``, ``motion_commands``,
            ``stops``, ``dropped``, ``grasps``, ``regrasps``, ``outcome``, ``stabilities``,
            ``objects``, ``gestures_commanded``, ``end_reason``, ``interrupted``,
            ``signal``, ``wall_s``, ``fps``, ``latency_ms_median``, ``latency_ms_p90``,
            ``frame_age_ms_median``, ``frame_age_ms_p90``, ``source_dropped``, ``swaps``.
        """
        return {"frames": self.frames, "processed": self.processed,
                "malformed": self.malformed, "rejected": self.rejected,
                "motion_commands": self.motion_commands, "stops": self.stops,
                "dropped": self.dropped, "grasps": self.grasps, "regrasps": self.regrasps,
                "outcome": self.outcome, "stabilities": list(self.stabilities),
                "objects": list(self.objects),
                "gestures_commanded": {str(k): int(v)
                                       for k, v in sorted(self.gestures_commanded.items())},
                "end_reason": self.end_reason, "interrupted": self.interrupted,
                "signal": self.signal, "wall_s": self.wall_s, "fps": self.fps,
                "latency_ms_median": {k: self.latency_ms(k) for k in self.latency_ns},
                "latency_ms_p90": {k: self.latency_ms(k, 90) for k in self.latency_ns},
                "frame_age_ms_median": self.frame_age_ms(), "frame_age_ms_p90":
                self.frame_age_ms(90), "source_dropped": self.source_dropped,
                "swaps": self.swaps}

    def count_exit_stop(self, *, dropped=False):
        """Count the stop that :class:`~vplnet.live.Robot` sends as it closes (its
        ``__exit__``, after the loop's own last stop), ``dropped`` if it did not leave."""
        self.stops += 1
        self.dropped += int(bool(dropped))

    def summary(self):
        """One line: frames, rate, the commands sent (stops as the robot got them: with the
        stop on exit once :meth:`count_exit_stop` counted it), latencies, frame ages."""
        lat = ", ".join(f"{s} {self.latency_ms(s):.2f}" for s in STAGES)
        return (f"{_n(self.frames, 'frame')} ({self.malformed} malformed, {self.rejected} "
                f"rejected) in {self.wall_s:.2f} s, {self.fps:.1f} frames/s; "
                f"{_n(self.motion_commands, 'motion command')}, {_n(self.stops, 'stop')}, "
                f"{self.dropped} dropped; median latency ms: {lat}"
                + (f"; frame age median {self.frame_age_ms():.1f} ms, "
                   f"{_n(self.source_dropped, 'frame')} dropped by the source (latest frame "
                   "only)" if self.frame_age_ns else ""))


def _n(count, noun):
    """``"1 stop"``, ``"2 stops"``, ``"0 stops"``."""
    return f"{count} {noun}" if count == 1 else f"{count} {noun}s"
