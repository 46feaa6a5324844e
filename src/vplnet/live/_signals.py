"""Signals that end a live run: SIGINT, SIGTERM and SIGHUP become exceptions in the main
thread, so that every ``finally`` and every ``Robot.__exit__`` on the way out runs and the
robot is sent a stop before the process ends.

Python's default for SIGTERM and SIGHUP is to end the process at once, with no clean-up:
a robot that was moving keeps its last twist until its own command timeout.  Inside
:func:`stop_on_signals` the three signals raise :class:`Terminated` (a
:class:`KeyboardInterrupt`, so code that handles Ctrl-C handles them too) the *first* time;
a signal that comes while the run is already stopping is ignored, so that a second Ctrl-C
or a ``kill`` repeated by a supervisor cannot cut the stop short.  A signal that the process
inherited as ignored (``nohup`` ignores SIGHUP; a shell ignores SIGINT for ``cmd &``) stays
ignored.  Nothing can catch SIGKILL: see ``docs/security.md`` for what stops the robot then.
"""

from __future__ import annotations

import contextlib
import signal
import threading

__all__ = ["Terminated", "stop_on_signals"]

SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                if hasattr(signal, name))

_active = []  # the state dict of the outermost stop_on_signals in force, if any


class Terminated(KeyboardInterrupt):
    """A run ended by a signal; ``signum`` says which (``exit_code``: 128 + signum)."""

    def __init__(self, signum):
        self.signum = int(signum)
        try:
            self.signame = signal.Signals(self.signum).name
        except ValueError:  # pragma: no cover - every signal we handle has a name
            self.signame = f"signal {self.signum}"
        super().__init__(self.signame)

    @property
    def exit_code(self):
        return 128 + self.signum


@contextlib.contextmanager
def stop_on_signals():
    """While the block runs, SIGINT / SIGTERM / SIGHUP raise :class:`Terminated` once.

    Yields a dict whose ``"signum"`` is the first signal received (or None).  Outside the
    main thread, or nested in another ``stop_on_signals``, it changes nothing (the
    outermost one is in force) and yields that one's dict.
    """
    if _active or threading.current_thread() is not threading.main_thread():
        yield _active[0] if _active else {"signum": None}
        return
    state = {"signum": None}

    def handler(signum, frame):
        if state["signum"] is not None:
            return  # already stopping: let the stop go out
        state["signum"] = signum
        raise Terminated(signum)

    previous = {}
    try:
        for s in SIGNALS:
            old = signal.getsignal(s)
            if old is signal.SIG_IGN:
                continue  # ignored by the parent on purpose (nohup, background job)
            previous[s] = old
            signal.signal(s, handler)
        _active.append(state)
        yield state
    finally:
        if state in _active:
            _active.remove(state)
        for s, old in previous.items():
            signal.signal(s, old if old is not None else signal.SIG_DFL)
