"""A ``python -m vplnet COMMAND`` process that serves the live view (``collect``, ``live
--teach``), for tests that drive it: its stderr read as it comes, the view's URL and token
taken from its "view on URL ... token ..." line (the URL carries the token: opening it logs
a browser in), a clean end by SIGTERM."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time

_VIEW = re.compile(r"view on (\S+).*\btoken:? ([\w-]+)\)")


class ViewURL(str):
    """The view's address ``http://HOST:PORT/`` (so that ``url + "state.json"`` and
    ``urlparse(url)`` work) that keeps the printed URL, which logs a browser in, as
    ``.login`` (``?token=...``): tests/browser.py's ``navigate`` opens that one."""

    def __new__(cls, printed):
        base = printed.split("?", 1)[0]
        self = super().__new__(cls, base)
        self.login = printed
        return self


class ServedCommand:
    """``python -m vplnet *argv``, waited for until its view is up (``start_s``)."""

    def __init__(self, argv, *, start_s=60.0):
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        self.proc = subprocess.Popen([sys.executable, "-m", "vplnet", *map(str, argv)],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True, env=env)
        self.lines = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        url, self.token = _VIEW.search(self.wait_line("view on ", start_s)).groups()
        self.url = ViewURL(url)

    def _read(self):
        for line in self.proc.stderr:
            self.lines.append(line.rstrip("\n"))

    def wait_line(self, text, timeout):
        """The first stderr line holding ``text``; an AssertionError (the process ended)
        when none comes within ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while True:
            found = [x for x in self.lines if text in x]
            if found:
                return found[0]
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise AssertionError(f"no line with {text!r}: {self.lines[-30:]}")
            time.sleep(0.02)

    def close(self):
        """SIGTERM (the clean end); returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._reader.join(5)
        return self.proc.returncode

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
