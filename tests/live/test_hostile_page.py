"""The live page's server against hostile clients (issue 22): bodies of the wrong JSON
shape answered 400 with the view's headers (item 16), and idle or slow connections that
never send a request bounded in number and time so that the page keeps answering and the
run goes on (item 4)."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/browser.py

from test_view import request  # noqa: E402
from test_view_controls import Events, controls, post  # noqa: E402
from vplnet.live import LiveView  # noqa: E402
from vplnet.live._web import CSP, SECURITY_HEADERS  # noqa: E402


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
