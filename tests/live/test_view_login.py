"""The view's token goes to the person, not to the page (issue 22, items 1 and 14): a raw
HTTP client that never saw the terminal gets a read-only page without the token and its
input is refused whatever Host and Origin it sends; the printed URL logs a browser in (an
HttpOnly, SameSite=Strict cookie, then a redirect to ``/``); ``--bind 0.0.0.0`` serves a
browser at the machine's address and ``--bind ::1`` its own printed URL; a press belongs
to the logged-in page, not to any other WebSocket client."""

import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/browser.py

from test_view import request  # noqa: E402
from test_view_controls import Events, _wait, controls, login, post  # noqa: E402
from vplnet.live import LiveView  # noqa: E402

PRESS = {"action": "press", "label": "gesture:left"}


def test_a_raw_client_that_never_saw_the_token_gets_no_token_and_no_input():
    ev = Events()
    with LiveView(controls=controls(), on_input=ev) as view:
        assert view.url == f"{view.base_url}?token={view.token}"
        # the page it fetches (with the Host it likes) has no token and no controls
        for host in (None, f"localhost:{view.port}"):
            status, headers, page = request(view.base_url, host=host)
            assert status == 200 and view.token.encode() not in page, host
            assert b'class="cls' not in page and b"vplnet-token" not in page
            assert b'<p id="read-only">read-only: to use the controls, open the URL' in page
            assert '"controls": null' in page.decode().replace("&quot;", '"')
            assert "set-cookie" not in {k.lower() for k in headers}
        # and its POSTs, with the Host and Origin of the page, are refused
        for token in ("", "x" * len(view.token)):
            status, _, body = post(view, PRESS, token=token)
            assert status == 403 and b"open the URL printed on the terminal" in body
        # a cookie of another run or another port is no login either
        bad = {"Cookie": f"vplnet-{view.port + 1}={view.token}; "
                         f"{view.cookie_name}=nope"}
        assert b'class="cls' not in request(view.base_url, headers=bad)[2]
        assert ev.pairs() == [] and view.held == set()


def test_the_printed_url_logs_the_browser_in_with_an_httponly_strict_cookie():
    ev = Events()
    with LiveView(controls=controls(), on_input=ev) as view:
        status, headers, body = request(view.url)
        assert status == 303 and headers["location"] == "/" and body == b""
        cookie = headers["set-cookie"]
        assert cookie.startswith(f"{view.cookie_name}={view.token};")
        assert "HttpOnly" in cookie and "SameSite=Strict" in cookie and "Path=/" in cookie
        assert headers["content-security-policy"]
        # a wrong or doubled token in the URL: 403, no cookie
        for q in ("token=" + "y" * len(view.token), f"token={view.token}&token=x",
                  "token="):
            status, headers, _ = request(view.base_url + "?" + q)
            assert status == 403 and "set-cookie" not in headers, q
        # the cookie: the controls on the page (still without the token) and input
        status, _, page = request(view.base_url, headers=login(view))
        assert status == 200 and b'class="cls' in page and view.token.encode() not in page
        h = {**login(view), "Origin": view.base_url.rstrip("/"),
             "Content-Type": "application/json"}
        status, _, _ = request(view.base_url + "input", "POST", headers=h,
                               body=b'{"action": "press", "label": "gesture:left"}')
        assert status == 200 and ev.pairs() == [("press", "gesture:left")]
        # the cookie does not replace the Origin check (another site's page)
        h["Origin"] = "http://evil.example"
        assert request(view.base_url + "input", "POST", headers=h,
                       body=b'{"action": "release", "label": "gesture:left"}')[0] == 403


def test_a_read_only_view_ignores_a_token_in_the_url():
    with LiveView() as view:
        assert view.url == view.base_url and view.token is None
        assert request(view.base_url + "?token=abc")[0] == 200


def test_bind_any_serves_a_browser_at_the_machines_address_and_no_other_name():
    import socket

    with LiveView(host="0.0.0.0", controls=controls(), on_input=Events(),
                  log=lambda m: None) as view:
        assert view.base_url == f"http://127.0.0.1:{view.port}/"
        p = view.port
        for host in (f"192.0.2.7:{p}", f"10.1.2.3:{p}", f"[fe80::1]:{p}",
                     f"{socket.gethostname()}:{p}", f"127.0.0.1:{p}"):
            assert request(view.base_url, host=host)[0] == 200, host
            status, _, _ = post(view, PRESS, host=host, origin=f"http://{host}")
            assert status == 200, host
            post(view, {"action": "release", "label": "gesture:left"}, host=host,
                 origin=f"http://{host}")
        for host in (f"evil.example:{p}", f"192.0.2.7:{p + 1}", "192.0.2.7",
                     f"[192.0.2.7]:{p}", f"192.0.2.7:{p}x", f"1.2.3.4.5:{p}"):
            assert request(view.base_url, host=host)[0] == 403, host


def test_bind_a_specific_address_serves_that_address_only():
    with LiveView(host="127.0.0.2", log=lambda m: None) as view:
        assert view.base_url == f"http://127.0.0.2:{view.port}/"
        assert request(view.base_url)[0] == 200  # Host 127.0.0.2:PORT
        assert request(view.base_url, host=f"192.0.2.7:{view.port}")[0] == 403


def test_bind_ipv6_loopback_answers_its_printed_url():
    with LiveView(host="::1", controls=controls(), on_input=Events()) as view:
        assert view.base_url == f"http://[::1]:{view.port}/"
        status, _, _ = request(view.url)  # Host [::1]:PORT, as a browser sends
        assert status == 303, status
        status, _, page = request(view.base_url, headers=login(view))
        assert status == 200 and b'class="cls' in page
        assert post(view, PRESS)[0] == 200  # Origin http://[::1]:PORT


def _ws(view, cookie=None):
    from websockets.sync.client import connect

    host = view.base_url[len("http://"):].rstrip("/")
    extra = {"Cookie": f"{view.cookie_name}={cookie}"} if cookie else None
    ws = connect(f"ws://{host}/ws", origin=f"http://{host}",
                 additional_headers=extra).__enter__()
    ws.recv(timeout=5)
    return ws


def test_a_press_is_released_when_the_logged_in_page_goes_even_with_other_sockets_open():
    """Item 14: another WebSocket client (no token needed: the read-only page) that stays
    connected does not keep the logged-in page's press held."""
    ev = Events()
    with LiveView(controls=controls(), on_input=ev) as view:
        page = _ws(view, cookie=view.token)
        stranger = _ws(view)
        assert post(view, PRESS)[0] == 200 and view.held == {"gesture:left"}
        page.close()
        assert _wait(lambda: view.held == set()), view.held
        assert ev.pairs() == [("press", "gesture:left"), ("release", "gesture:left")]
        # a press with only the stranger's socket open is not released by it going
        assert post(view, PRESS)[0] == 200
        stranger.close()
        time.sleep(0.3)
        assert view.held == {"gesture:left"}


@pytest.mark.parametrize("path", ["", "state.json"])
def test_get_needs_no_login_for_what_the_read_only_page_shows(path):
    with LiveView(controls=controls(), on_input=Events()) as view:
        assert request(view.base_url + path)[0] == 200
