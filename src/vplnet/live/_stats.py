"""The live loop's clock and its statistics: :class:`SystemClock`, what the dead-man
watchdog waits on (a test's fake clock replaces it), and :class:`LoopStats`, the figures of
a run (frames, rejections, commands, latencies per stage, frame ages).

Bounded for runs of days: the latencies and frame ages are summarised as they come
(:class:`StreamingSummary`: count, mean, min, max and quantiles from a fixed log-spaced
histogram, within :data:`QUANTILE_REL_ERROR` of the exact ones), and only the last
:data:`RECENT` values of each are kept as lists (what the live view plots); the judged
stabilities and objects keep the last :data:`RECENT_GRASPS` grasp attempts.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

__all__ = ["QUANTILE_REL_ERROR", "RECENT", "RECENT_GRASPS", "STAGES", "LoopStats",
           "StreamingSummary", "SystemClock"]

STAGES = ("preprocess", "classify", "command", "total")
#: The last values of each latency stage and of the frame ages kept as lists (the view's).
RECENT = 1024
#: The last grasp attempts whose judged stability and object are kept.
RECENT_GRASPS = 1000
#: A quantile of :class:`StreamingSummary` is within this relative error of numpy's exact
#: ``np.percentile`` of the same (positive) values.
QUANTILE_REL_ERROR = 0.005


def _keep_last(values, n):
    """Cut the list ``values`` to its last ``n`` items once it holds ``2 n`` (amortised
    O(1); one slice deletion, atomic for a reader in another thread)."""
    if len(values) >= 2 * n:
        del values[:len(values) - n]


class StreamingSummary:
    """Count, mean, min, max and quantiles of a stream of numbers, in bounded memory.

    The quantiles come from a fixed log-spaced histogram of the magnitudes (DDSketch's
    bins: bin ``i`` holds ``[gamma**(i-1), gamma**i)`` with ``gamma = (1 + a) / (1 - a)``,
    and stands for ``2 gamma**i / (gamma + 1)``), negative values in a mirror of it and
    values of magnitude below 1 (0 ns) in a bin of their own.  Every value's stand-in is
    within ``a`` of it (relative), so a quantile interpolated between two ranks as
    ``np.percentile`` does is within ``a`` (:data:`QUANTILE_REL_ERROR`) of numpy's exact
    one on the same values (positive values; for values of both signs, within ``a`` of the
    magnitudes).  At most ~3,300 bins per sign up to 1e14 (28 hours in ns): memory stays
    bounded whatever the run's length; larger values share the last bin (the max is exact).

    Parameters
    ----------
    rel_error : float, default QUANTILE_REL_ERROR
    """

    _TOP = 1e14

    def __init__(self, rel_error=QUANTILE_REL_ERROR):
        if not 0 < rel_error < 0.5:
            raise ValueError(f"rel_error={rel_error!r}; expected a number in (0, 0.5)")
        self.rel_error = float(rel_error)
        self._gamma = (1 + rel_error) / (1 - rel_error)
        self._inv_log_gamma = 1 / math.log(self._gamma)
        self._top = math.ceil(math.log(self._TOP) * self._inv_log_gamma)
        self._pos, self._neg = {}, {}  # bin -> count, of the positive / negative values
        self._zero = 0  # values of magnitude below 1
        self._min, self._max = math.inf, -math.inf
        self.count = 0
        self.total = 0.0

    def add(self, value, _log=math.log):
        """Count one value (a finite number; NaN and infinities are left out)."""
        v = float(value)
        if not -math.inf < v < math.inf:
            return
        self.count += 1
        self.total += v
        if v < self._min:  # noqa: PLR1730 - the hot path: no call
            self._min = v
        if v > self._max:  # noqa: PLR1730
            self._max = v
        if v >= 1.0:
            bins, i = self._pos, int(_log(v) * self._inv_log_gamma) + 1
        elif v <= -1.0:
            bins, i = self._neg, int(_log(-v) * self._inv_log_gamma) + 1
        else:
            self._zero += 1
            return
        if i > self._top:  # noqa: PLR1730
            i = self._top
        bins[i] = bins.get(i, 0) + 1

    @property
    def min(self):
        """The smallest value counted (None when empty)."""
        return self._min if self.count else None

    @property
    def max(self):
        """The largest value counted (None when empty)."""
        return self._max if self.count else None

    @property
    def mean(self):
        return self.total / self.count if self.count else float("nan")

    def _value(self, i, sign):
        return sign * 2 * self._gamma ** i / (self._gamma + 1)

    def _at_ranks(self, ranks):
        """The stand-ins of the values at 0-based ``ranks`` (ascending), in one walk."""
        out, seen, r = [], 0, 0
        groups = ([(self._value(i, -1), self._neg[i]) for i in sorted(self._neg, reverse=True)]
                  + [(0.0, self._zero)]
                  + [(self._value(i, 1), self._pos[i]) for i in sorted(self._pos)])
        for value, n in groups:
            seen += n
            while r < len(ranks) and ranks[r] < seen:
                out.append(min(max(value, self._min), self._max))
                r += 1
        return out

    def quantile(self, q):
        """The ``q``-th percentile (0-100), interpolated as ``np.percentile``'s default;
        NaN when empty."""
        if not self.count:
            return float("nan")
        pos = q / 100 * (self.count - 1)
        lo = math.floor(pos)
        hi = min(lo + 1, self.count - 1)
        a, b = self._at_ranks([lo, hi])
        ends = {0: self._min, self.count - 1: self._max}  # the ends are exact
        a, b = ends.get(lo, a), ends.get(hi, b)
        return a + (pos - lo) * (b - a)

    def median(self):
        return self.quantile(50)

    def __len__(self):
        return self.count

    def __repr__(self):
        return (f"StreamingSummary(count={self.count}, mean={self.mean:.6g}, "
                f"median={self.median():.6g}, max={self.max})")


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
        The judged stability and object of each grasp attempt, in order (the last
        :data:`RECENT_GRASPS`; ``grasps`` counts them all).
    end_reason : str
    interrupted : bool
        Ended by Ctrl-C or a signal.
    signal : str or None
        The signal that ended the run (``"SIGINT"``, ``"SIGTERM"``, ``"SIGHUP"``), if any.
    latency_ns : dict of str to list of int
        Per stage (``preprocess``, ``classify``, ``command``, ``total``), the latencies of
        the last processed frames (at least :data:`RECENT` once that many came, at most
        twice as many: the list is cut as it grows).
    latency : dict of str to StreamingSummary
        Per stage, every processed frame's latency summarised (:meth:`add_latency`): the
        summary's medians and p90s.
    wall_s : float
    gestures_commanded : Counter of str
        Frames on which each gesture moved the robot.
    frame_age_ns : list of int
        The last frames' ages (as ``latency_ns``), for a source with live stamps (a ROS
        topic): a frame's age when the loop took it (now minus its stamp).
    frame_age : StreamingSummary
        Every frame's age summarised (:meth:`add_frame_age`).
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
    latency: dict = field(default_factory=lambda: {s: StreamingSummary() for s in STAGES},
                          repr=False)
    frame_age: StreamingSummary = field(default_factory=StreamingSummary, repr=False)

    def add_latency(self, latencies):
        """Count one processed frame's latencies (``{stage: ns}``): into the summaries
        and the recent lists."""
        for k, v in latencies.items():
            recent = self.latency_ns.setdefault(k, [])
            recent.append(v)
            _keep_last(recent, RECENT)
            summary = self.latency.get(k)
            if summary is None:
                summary = self.latency[k] = StreamingSummary()
            summary.add(v)

    def add_frame_age(self, age_ns):
        """Count one frame's age (ns)."""
        self.frame_age_ns.append(age_ns)
        _keep_last(self.frame_age_ns, RECENT)
        self.frame_age.add(age_ns)

    def add_judgement(self, stability, obj):
        """Count one grasp attempt's judged stability and object (the last
        :data:`RECENT_GRASPS` kept)."""
        self.stabilities.append(stability)
        self.objects.append(obj)
        _keep_last(self.stabilities, RECENT_GRASPS)
        _keep_last(self.objects, RECENT_GRASPS)

    @property
    def fps(self):
        return self.frames / self.wall_s if self.wall_s > 0 else float("nan")

    def latency_ms(self, stage="total", q=50):
        """The ``q``-th percentile of a stage's latencies (ms; NaN without frames): exact
        while the run's frames all fit in the recent list, else from the summary (within
        :data:`QUANTILE_REL_ERROR`)."""
        return _quantile_ms(self.latency_ns.get(stage, []), self.latency.get(stage), q)

    def frame_age_ms(self, q=50):
        """The ``q``-th percentile of the frames' ages (ms; NaN without live stamps), as
        :meth:`latency_ms`."""
        return _quantile_ms(self.frame_age_ns, self.frame_age, q)

    def to_dict(self):
        """Every figure as plain JSON-able values (what ``vplnet live --stats-json`` writes).

        The per-frame latencies are summarised per stage: ``latency_ms_median`` and
        ``latency_ms_p90`` (ms; NaN for a stage without frames; exact up to :data:`RECENT`
        frames, then within :data:`QUANTILE_REL_ERROR`), ``latency_ms_mean`` and
        ``latency_ms_max``; the frames' ages as ``frame_age_ms_median`` and
        ``frame_age_ms_p90``; ``fps`` is added.

        Returns
        -------
        dict
            ``frames``, ``processed``, ``malformed``, ``rejected``, ``motion_commands``,
            ``stops``, ``dropped``, ``grasps``, ``regrasps``, ``outcome``, ``stabilities``,
            ``objects``, ``gestures_commanded``, ``end_reason``, ``interrupted``,
            ``signal``, ``wall_s``, ``fps``, ``latency_ms_median``, ``latency_ms_p90``,
            ``latency_ms_mean``, ``latency_ms_max``, ``frame_age_ms_median``,
            ``frame_age_ms_p90``, ``source_dropped``, ``swaps``.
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
                "latency_ms_mean": {k: self._mean_ms(k) for k in self.latency_ns},
                "latency_ms_max": {k: self._max_ms(k) for k in self.latency_ns},
                "frame_age_ms_median": self.frame_age_ms(), "frame_age_ms_p90":
                self.frame_age_ms(90), "source_dropped": self.source_dropped,
                "swaps": self.swaps}

    def _mean_ms(self, stage):
        summary, recent = self.latency.get(stage), self.latency_ns.get(stage, [])
        if summary is not None and summary.count > len(recent):
            return summary.mean / 1e6
        return float(np.mean(recent)) / 1e6 if recent else float("nan")

    def _max_ms(self, stage):
        summary, recent = self.latency.get(stage), self.latency_ns.get(stage, [])
        if summary is not None and summary.count > len(recent):
            return summary.max / 1e6
        return float(np.max(recent)) / 1e6 if recent else float("nan")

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


def _quantile_ms(recent, summary, q):
    """A percentile in ms: exact from ``recent`` while it holds every value counted, else
    from ``summary``."""
    if summary is not None and summary.count > len(recent):
        return summary.quantile(q) / 1e6
    return float(np.percentile(recent, q)) / 1e6 if len(recent) else float("nan")


def _n(count, noun):
    """``"1 stop"``, ``"2 stops"``, ``"0 stops"``."""
    return f"{count} {noun}" if count == 1 else f"{count} {noun}s"
