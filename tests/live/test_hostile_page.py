"""The live page's server against hostile clients (issue 22): bodies of the wrong JSON
shape answered 400 with the view's headers (item 16), and idle or slow connections that
never send a request bounded in number and time so that the page keeps answering and the
run goes on (item 4)."""

import errno
import json
import os
import signal
import socket
import sys
import time
from pathlib import Path
from urllib.parse import urlparse

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/browser.py

from test_view import request  # noqa: E402
from test_view_controls import Events, controls, post  # noqa: E402
from vplnet.live import LiveView  # noqa: E402
from vplnet.live._web import BACKLOG, CSP, SECURITY_HEADERS  # noqa: E402


def _has_view_headers(headers):
    h = {k.lower(): v for k, v in headers.items()}
    assert h.get("content-security-policy") == CSP, headers
    for k, v in SECURITY_HEADERS.items():
        assert h.get(k.lower()) == v, (k, headers)


# -- item 16: a body of the wrong shape is a 400, never a 500 ------------------------------
@pytest.mark.parametrize("body", [
    {"action": {}, "label": "gesture:left"},  # an unhashable action: was a 500
    {"action": [], "label": []},
    {"action": {}},
    [],
    ["press", "gesture:left"],
    {"action": "press", "label": 3},
    {"action": 1, "label": "gesture:left"},
    b"[" * 1000,  # nested past the recursion limit: was a 500
    b"\xff\xfe",
    "null",
])
def test_a_body_of_the_wrong_json_shape_is_a_400_with_the_views_headers(body):
    ev = Events()
    logged = []
    with LiveView(controls=controls(), on_input=ev, log=logged.append) as view:
        status, headers, text = post(view, body)
        assert status == 400, (status, text)
        assert text.startswith(b"vplnet view: "), text
        _has_view_headers(headers)
        # the server goes on: a good press still works
        status, _, _ = post(view, {"action": "press", "label": "gesture:left"})
        assert status == 200
    assert ev.pairs() == [("press", "gesture:left")]
    assert not [x for x in logged if "failed" in x], logged


def test_an_unexpected_error_in_a_route_is_a_500_with_the_views_headers_and_one_line():
    logged = []
    with LiveView(log=logged.append) as view:
        def broken():
            raise RuntimeError("boom")

        view.state = broken
        status, headers, text = request(view.base_url + "state.json")
        assert status == 500 and text.startswith(b"vplnet view: the request failed"), text
        _has_view_headers(headers)
        status, _, _ = request(view.base_url + "frame.png")  # and the server goes on
        assert status == 200
    assert logged == ["view: a request failed (RuntimeError: boom)"], logged


# -- item 4: idle and slow connections bounded; the page answers; a capture that fails ----
def _server_fds():
    return len(os.listdir("/proc/self/fd"))


def _closed_by_server(sock, timeout=5.0):
    """Whether the server closed ``sock`` (recv gives b"" or a reset) within ``timeout``;
    what it sent before, if anything."""
    sock.settimeout(timeout)
    got = b""
    try:
        while True:
            chunk = sock.recv(4096)
            if not chunk:
                return True, got
            got += chunk
    except (ConnectionResetError, BrokenPipeError):
        return True, got
    except socket.timeout:
        return False, got


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc/self/fd")
def test_hundreds_of_idle_connections_leave_the_page_answering_and_the_fds_bounded(capfd):
    logged = []
    with LiveView(controls=controls(), on_input=Events(), log=logged.append) as view:
        web = view._web
        assert 8 <= web.max_connections <= 128
        before = _server_fds()
        socks = [socket.create_connection(("127.0.0.1", view.port)) for _ in range(300)]
        try:
            time.sleep(0.5)
            t0 = time.perf_counter()
            status, headers, page = request(view.base_url)
            assert status == 200 and time.perf_counter() - t0 < 5.0
            _has_view_headers(headers)
            assert post(view, {"action": "press", "label": "gesture:left"})[0] == 200
            # the server's side: at most max_connections of them, and the accepts of one
            # event-loop tick whose eviction may still be closing (before: all 300)
            server_side = _server_fds() - before - len(socks)
            assert server_side <= web.max_connections + BACKLOG, (server_side,
                                                                  web.max_connections)
            assert web.evicted >= 300 - web.max_connections
        finally:
            for s in socks:
                s.close()
    out, err = capfd.readouterr()
    assert "Traceback" not in out + err and "out of system resource" not in err, err[-2000:]
    assert logged == [], logged


def test_a_connection_without_a_request_head_in_time_is_closed(monkeypatch):
    with LiveView() as view:
        view._web.head_timeout_s = 0.5
        host = f"127.0.0.1:{view.port}".encode()
        silent = socket.create_connection(("127.0.0.1", view.port))
        trickle = socket.create_connection(("127.0.0.1", view.port))
        t0 = time.monotonic()
        cut = False
        for ch in b"GET /state.json HTTP/1.1\r\nHost: " + host:  # slowloris: never done
            try:
                trickle.sendall(bytes([ch]))
            except OSError:  # closed by the server (a reset)
                cut = True
                break
            time.sleep(0.05)
        assert time.monotonic() - t0 < 1.5
        assert _closed_by_server(silent, 1.0)[0]
        assert cut or _closed_by_server(trickle, 1.0)[0]
        # after a response, the next head has the same time (a keep-alive that trickles)
        kept = socket.create_connection(("127.0.0.1", view.port))
        kept.sendall(b"GET /state.json HTTP/1.1\r\nHost: " + host + b"\r\n\r\n")
        kept.settimeout(2)
        assert kept.recv(4096).startswith(b"HTTP/1.1 200")
        kept.sendall(b"GET /sta")
        closed, _ = _closed_by_server(kept, 2.0)
        assert closed and view._web.timed_out >= 3
        # a prompt request is served as before
        assert request(view.base_url + "state.json")[0] == 200


def test_a_post_body_that_does_not_come_in_time_is_a_408(monkeypatch):
    from vplnet.live import _web

    monkeypatch.setattr(_web, "BODY_TIMEOUT_S", 0.5)
    with LiveView(controls=controls(), on_input=Events()) as view:
        s = socket.create_connection(("127.0.0.1", view.port))
        base = view.base_url.rstrip("/")
        s.sendall(f"POST /input HTTP/1.1\r\nHost: 127.0.0.1:{view.port}\r\nOrigin: {base}\r\n"
                  f"X-VPLNet-Token: {view.token}\r\nContent-Type: application/json\r\n"
                  "Content-Length: 100\r\n\r\n{".encode())
        closed, got = _closed_by_server(s, 3.0)
        assert got.startswith(b"HTTP/1.1 408"), got
        assert b"the body did not come within 0.5 s" in got and closed


def test_when_every_connection_is_busy_a_new_one_is_answered_503():
    from vplnet.live import _web

    with LiveView(controls=controls(), on_input=Events()) as view:
        view._web.max_connections = 3
        busy = []
        base = view.base_url.rstrip("/")
        for _ in range(3):  # requests in progress (their bodies still to come)
            s = socket.create_connection(("127.0.0.1", view.port))
            s.sendall(f"POST /input HTTP/1.1\r\nHost: 127.0.0.1:{view.port}\r\n"
                      f"Origin: {base}\r\nX-VPLNet-Token: {view.token}\r\n"
                      "Content-Type: application/json\r\nContent-Length: 100\r\n\r\n".encode())
            busy.append(s)
        time.sleep(0.3)
        status, headers, body = request(view.base_url + "state.json")
        assert status == 503 and b"too many connections" in body
        _has_view_headers(headers)
        assert view._web.busy == 1
        for s in busy:
            s.close()
        time.sleep(0.3)
        assert request(view.base_url + "state.json")[0] == 200
        assert _web.BODY_TIMEOUT_S > 0


def test_read_only_websockets_are_bounded_and_the_logged_in_page_always_gets_one():
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    from vplnet.live._web import MAX_VIEWERS

    with LiveView(controls=controls(), on_input=Events()) as view:
        host = view.base_url[len("http://"):].rstrip("/")

        def ws(cookie=None):
            extra = {"Cookie": f"{view.cookie_name}={cookie}"} if cookie else None
            return connect(f"ws://{host}/ws", origin=f"http://{host}",
                           additional_headers=extra, open_timeout=5).__enter__()

        viewers = [ws() for _ in range(MAX_VIEWERS)]
        try:
            with pytest.raises(InvalidStatus):
                ws()
            page = ws(view.token)  # the logged-in page's socket is taken
            assert page.recv(timeout=5)
            page.close()
        finally:
            for v in viewers:
                v.close()


def test_event_loop_errors_are_one_line_a_second_not_tracebacks(capfd):
    logged = []
    with LiveView(log=logged.append) as view:
        loop = view._web.loop
        ctx = {"message": "socket.accept() out of system resource",
               "exception": OSError(24, "Too many open files")}
        for _ in range(5):
            loop.call_soon_threadsafe(loop.call_exception_handler, ctx)
        time.sleep(0.3)
    assert logged == ["view: the server: socket.accept() out of system resource (OSError: "
                      "[Errno 24] Too many open files)"], logged
    assert "Traceback" not in "".join(capfd.readouterr())


def test_a_capture_whose_write_fails_ends_its_hold_says_why_and_the_run_goes_on(
        tmp_path, monkeypatch):
    from test_collect import collect, rows

    from vplnet.data import SetAppender

    real = SetAppender._write_png
    calls = []

    def flaky(self, png):
        calls.append(1)
        if len(calls) == 1:
            raise OSError(errno.EMFILE, "Too many open files")
        return real(self, png)

    monkeypatch.setattr(SetAppender, "_write_png", flaky)
    logs = []
    script = {1: [("press", "gesture:left")], 4: [("press", "gesture:left")],
              5: [("release", "gesture:left")]}
    _, stats, src = collect(tmp_path, 10, script, log=logs.append, every=100)
    assert stats.frames == 10 and src.closed == 1 and stats.end_reason
    assert stats.captures["gesture:left"] == 1, stats
    assert len(stats.refused) == 1
    assert stats.refused[0] == ("gesture:left not recorded: [Errno 24] Too many open files "
                                f"(writing to the set {tmp_path / 'set'})"), stats.refused
    assert logs[-1] == stats.refused[0] or stats.refused[0] in logs
    assert len(rows(tmp_path)) == 1


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc and prlimit")
def test_a_collect_run_flooded_with_idle_connections_keeps_answering_and_capturing(
        tmp_path):
    """The issue's run: 1,100 plain TCP connects (no token) to a `vplnet collect` whose
    process may open 1,024 files; the page answers, the process stays under its limit, the
    terminal gets no traceback, and a held class is still captured."""
    import resource

    pytest.importorskip("vplnet.sim")
    from served import ServedCommand

    out = tmp_path / "set"
    with ServedCommand(["collect", "--source", "sim", "--out", out, "--classes",
                        "gesture:left", "--every", 2, "--fps", 30]) as run:
        resource.prlimit(run.proc.pid, resource.RLIMIT_NOFILE, (1024, 1024))
        u = urlparse(run.url)
        socks = []
        t0 = time.monotonic()
        connect_s = None
        try:
            for _ in range(1100):
                socks.append(socket.create_connection((u.hostname, u.port)))
            connect_s = time.monotonic() - t0
            time.sleep(1.0)
            n_fds = len(os.listdir(f"/proc/{run.proc.pid}/fd"))
            assert n_fds < 600, n_fds
            assert request(run.url + "state.json")[0] == 200
            headers = {"Content-Type": "application/json", "Origin": run.url.rstrip("/"),
                       "X-VPLNet-Token": run.token}
            for action in ("press", "release"):
                time.sleep(1.0 if action == "release" else 0)
                body = json.dumps({"action": action, "label": "gesture:left"}).encode()
                status = request(run.url + "input", "POST", headers=headers, body=body)[0]
                assert status == 200, (action, status)
            deadline = time.monotonic() + 10
            while not _rows(out) and time.monotonic() < deadline:
                time.sleep(0.05)
            assert _rows(out), run.lines[-20:]
            # (a queue of the per-tick accepts only, 64, overflowed: each connect past it
            # waited out a SYN retry, 10 s for the 1,100; 0.2 s here on an idle machine)
            assert connect_s < 8, f"1100 connects took {connect_s:.1f} s"
        finally:
            for s in socks:
                s.close()
        assert run.proc.poll() is None, run.lines[-20:]
        assert run.close() == 128 + signal.SIGTERM, run.lines[-20:]  # its clean end
    text = "\n".join(run.lines)
    assert "Traceback" not in text and "out of system resource" not in text, text[-3000:]
    assert "Too many open files" not in text, text[-3000:]
    assert f"{len(_rows(out))} windows captured (gesture:left {len(_rows(out))})" in text
    assert len(_rows(out)) >= 1


def _rows(out):
    try:
        return (out / "labels.csv").read_text().splitlines()[1:]
    except FileNotFoundError:
        return []
