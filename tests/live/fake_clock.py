"""A fake clock for :class:`~vplnet.live.LiveLoop` (its ``clock`` parameter), a frame source
and a robot stream on it: the live tests' time moves only when a test says so.

:class:`FakeClock` has what the loop asks of a clock (``monotonic_ns``, ``wait``) and a
driver's side: ``advance(s)`` / ``sleep(s)`` move the time forward, step by step to every
deadline of a thread waiting on it, and after each step wait (in real time) until every
such thread has done its work and waits again, with a deadline still ahead, or has ended.
So when ``advance`` returns, the dead-man watchdog has seen every tick up to the new time,
whatever the load of the machine: the outcome of a test does not depend on real timing.
"""

import io
import json
import threading

from vplnet.live import ArraySource

_POLL_S = 0.002  # real seconds: how often a waiter looks at its event (not at the time)


class FakeClock:
    """A monotonic clock that moves only on :meth:`advance` or :meth:`sleep`; thread-safe.

    Parameters
    ----------
    start_s : float, default 0.0
        The time at the start, in seconds.
    sleepers : int, default 1
        Threads that must have waited on the clock before it first moves (the loop's
        watchdog): time does not pass before they are there to see it.
    real_timeout_s : float, default 10.0
        How long (real seconds) :meth:`advance` waits for the waiting threads to catch up
        before it fails the test.
    """

    def __init__(self, start_s=0.0, *, sleepers=1, real_timeout_s=10.0):
        self._cond = threading.Condition()
        self._now_ns = round(start_s * 1e9)
        self._sleepers = int(sleepers)
        self._timeout = float(real_timeout_s)
        self._waiting = {}  # thread -> deadline (ns) of the threads in wait() now
        self._known = set()  # every thread that has waited on the clock

    # -- the loop's side (what LiveLoop asks of a clock) --------------------------------
    def monotonic_ns(self):
        with self._cond:
            return self._now_ns

    def monotonic(self):
        return self.monotonic_ns() / 1e9

    def wait(self, event, timeout):
        """Wait until ``event`` is set or the clock has moved ``timeout`` seconds on;
        return whether it is set."""
        me = threading.current_thread()
        with self._cond:
            deadline = self._now_ns + round(timeout * 1e9)
            self._known.add(me)
            self._waiting[me] = deadline
            self._cond.notify_all()
            try:
                while not event.is_set() and self._now_ns < deadline:
                    self._cond.wait(_POLL_S)
            finally:
                del self._waiting[me]
                self._cond.notify_all()
        return event.is_set()

    # -- the driver's side ----------------------------------------------------------------
    def advance(self, seconds):
        """Move the time ``seconds`` on, stopping at each waiting thread's deadline on the
        way until that thread has caught up."""
        if seconds < 0:
            raise ValueError(f"a monotonic clock does not go back ({seconds} s)")
        me = threading.current_thread()
        with self._cond:
            self.await_waiters(self._sleepers)
            target = self._now_ns + round(seconds * 1e9)
            while True:
                ahead = [d for t, d in self._waiting.items() if t is not me and d <= target]
                self._now_ns = max(self._now_ns, min(ahead, default=target))
                self._cond.notify_all()
                self._until(lambda: self._settled(me), "the waiting threads to catch up")
                if self._now_ns >= target:
                    return

    sleep = advance  # the sleeper's time passes for everyone: a camera that hangs, say

    def await_waiters(self, n):
        """Block (in real time) until ``n`` threads other than this one have waited on the
        clock (a thread just started that is to see the time pass, say)."""
        me = threading.current_thread()
        with self._cond:
            self._until(lambda: len(self._known - {me}) >= n,
                        f"{n} thread(s) to wait on the clock")

    def _settled(self, me):
        """Every other thread that waits on the clock waits again with a deadline ahead,
        or has ended."""
        return all(t in self._waiting and self._waiting[t] > self._now_ns
                   for t in self._known if t is not me and t.is_alive())

    def _until(self, predicate, what):
        if not self._cond.wait_for(predicate, self._timeout):
            raise AssertionError(f"FakeClock: waited {self._timeout:g} real s for {what}")


class ClockSource(ArraySource):
    """An :class:`~vplnet.live.ArraySource` on a fake clock: each frame is stamped with the
    clock's time and comes ``frame_s`` after the one before (the clock advances)."""

    def __init__(self, frames, clock, *, frame_s=1 / 30, name="recorded frames"):
        super().__init__(frames, name=name)
        self.clock, self.frame_s = clock, frame_s

    def _read(self):
        if self.frames_read and self.frame_s:
            self.clock.advance(self.frame_s)
        return super()._read()

    def _timestamp(self):
        return self.clock.monotonic_ns()


class ClockedLines(io.StringIO):
    """A stream for :class:`~vplnet.live.JsonlRobot` that notes the fake time at which each
    command was written."""

    def __init__(self, clock):
        super().__init__()
        self.clock, self.times = clock, []

    def write(self, s):
        self.times.extend([self.clock.monotonic()] * s.count("\n"))
        return super().write(s)

    def commands(self):
        """``[(t, command)]``: each command (a dict) and the fake time it was sent."""
        return [(t, json.loads(x)) for t, x in zip(self.times, self.getvalue().splitlines())]
