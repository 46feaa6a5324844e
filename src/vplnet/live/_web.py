"""The live view's server: Starlette on uvicorn, in a thread with its own event loop.

:class:`WebServer` binds the socket in the caller's thread (so that a port in use is a
clear error there, naming ``host:port``), then runs uvicorn on it in a daemon thread
``vplnet-view``.  An exception that ends that thread goes to ``threading.excepthook``: a
:class:`~vplnet.live.LiveLoop` running then stops the robot and fails the run.  A server
that stops while nobody asked it to raises too, so that it ends the same way.

The routes (every one behind the Host check; every response with the view's security
headers):

* ``GET``/``HEAD`` ``/``, ``/view.js``, ``/view.css``, ``/state.json``, ``/frame.png``,
  ``/window.png``;
* ``/ws``: a WebSocket (its upgrade also needs this server's ``Origin``) on which the
  server pushes, whenever the view has something new and at most ``max_fps`` times a
  second, the state (a text message, JSON), the frame (binary: ``b"F"`` + JPEG) and the
  window (binary: ``b"W"`` + PNG); only the latest of each, one client's send at a time,
  so a slow client skips frames instead of queueing them; a message from the client
  closes it (1003: input goes by POST);
* ``POST /input`` (with controls only; 405 without): ``{"action": ..., "label": ...}``.

What a client that never saw the token can hold (``docs/security.md``): at most
:attr:`WebServer.max_connections` connections at once (HTTP and WebSocket; fewer where the
process may open few files); a connection over it evicts the oldest one that is waiting
for a request (idle or trickling a request's head), or is answered 503 and closed when
every one is busy; a connection has :data:`HEAD_TIMEOUT_S` from its connect, and from the
end of each response, to send a complete request head (uvicorn's own keep-alive timeout
closes an idle one sooner), and a ``POST /input`` body must come within
:data:`BODY_TIMEOUT_S` (408); at most :data:`MAX_VIEWERS` read-only WebSockets (a
logged-in page's socket is always taken).  A failure of the server's event loop (an
``accept`` out of file descriptors) is one log line a second, not a traceback.

Starlette and uvicorn are the ``live`` extra; they are imported when a view starts.
"""

from __future__ import annotations

import asyncio
import json
import socket
import threading
import time

__all__ = ["BODY_TIMEOUT_S", "CSP", "HEAD_TIMEOUT_S", "MAX_BODY", "MAX_CONNECTIONS",
           "MAX_VIEWERS", "TOKEN_HEADER", "TOKEN_QUERY", "WebServer"]

# Scripts only from the view itself (no inline script, no eval, no inline event handlers);
# fetches and the WebSocket only to it; images from it and from the blob: URLs its script
# makes of pushed frames; styles from it and inline (the server-rendered page positions
# the rectangle, the strip and the bars with style attributes); no framing, no forms.
CSP = ("default-src 'none'; script-src 'self'; connect-src 'self'; img-src 'self' blob:; "
       "style-src 'self' 'unsafe-inline'; base-uri 'none'; form-action 'none'; "
       "frame-ancestors 'none'")
MAX_BODY = 1024  # bytes of a POST /input body
TOKEN_HEADER = "X-VPLNet-Token"
TOKEN_QUERY = "token"  # GET /?token=TOKEN: the printed URL, exchanged for the login cookie

SECURITY_HEADERS = {
    "Cache-Control": "no-store", "X-Content-Type-Options": "nosniff",
    "X-Frame-Options": "DENY", "Referrer-Policy": "no-referrer",
    "Cross-Origin-Resource-Policy": "same-origin",
}
START_TIMEOUT_S = 10.0
CLOSE_TIMEOUT_S = 3.0
MAX_CONNECTIONS = 128  # open at once, HTTP and WebSocket (fewer under a low RLIMIT_NOFILE)
HEAD_TIMEOUT_S = 10.0  # from a connect or a response's end to a complete request head
BODY_TIMEOUT_S = 5.0  # to read a POST /input body
MAX_VIEWERS = 16  # read-only WebSockets at once (a logged-in page's socket: always)
BACKLOG = 64  # connections accepted in one event-loop tick (file descriptors at once)
LISTEN_QUEUE = 1024  # connections the kernel holds until they are accepted (no descriptor)
LINGER_S = 1.0  # a refused connection's 503 has this long to be read
MAX_LINGERING = 16  # refused connections lingering at once; beyond, closed without a 503


def max_connections(limit=MAX_CONNECTIONS):
    """``limit``, or fewer where this process may open few files: a quarter of what the
    soft ``RLIMIT_NOFILE`` leaves after :data:`BACKLOG` and 64 for everything else (the
    set's files, the source, the model), at least 8."""
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
    except (ImportError, OSError, ValueError):
        return limit
    if soft == resource.RLIM_INFINITY:
        return limit
    return max(8, min(limit, (soft - BACKLOG - 64) // 4))


_BUSY_TEXT = b"vplnet view: too many connections; try it again\n"
_BUSY = (b"HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain; charset=utf-8\r\n"
         + "".join(f"{k}: {v}\r\n" for k, v in
                   {**SECURITY_HEADERS, "Content-Security-Policy": CSP}.items()).encode()
         + b"Retry-After: 1\r\nConnection: close\r\nContent-Length: %d\r\n\r\n%s"
         % (len(_BUSY_TEXT), _BUSY_TEXT))


def _protocol(web):
    """uvicorn's h11 protocol with the bounds of :class:`WebServer` ``web``: the number of
    connections, and the time a connection may take to send a request head."""
    from uvicorn.protocols.http.h11_impl import H11Protocol

    class Bounded(H11Protocol):
        def connection_made(self, transport):
            super().connection_made(transport)
            self._upgraded = False
            self._since = time.monotonic()
            self._timer = None
            self._waited = None
            self._arm()
            if len(self.connections) <= web.max_connections:
                return
            idle = [c for c in self.connections if isinstance(c, Bounded) and c is not self
                    and c._idle()]
            if idle:  # the oldest that never sent a request goes first, then keep-alives
                victim = min(idle, key=lambda c: (c.cycle is not None, c._since))
                web.evicted += 1
                victim._close()
            else:  # every connection is busy: this one is refused
                web.busy += 1
                self._refuse()

        def _refuse(self):
            """A 503, then the connection closed: at once when many refused ones still
            linger, else after LINGER_S (closed at once, a request the client sent and we
            did not read makes the kernel send a reset, which discards the 503)."""
            self._disarm()
            self.connections.discard(self)
            if len(web.lingering) >= MAX_LINGERING or not self.transport.can_write_eof():
                self.transport.abort()
                return
            transport = self.transport
            web.lingering.add(transport)
            transport.write(_BUSY)
            transport.write_eof()

            def close():
                web.lingering.discard(transport)
                transport.abort()

            self.loop.call_later(LINGER_S, close)

        def _idle(self):
            """Waiting for a request head (none sent yet, or a response complete)."""
            return (not self._upgraded and not self.transport.is_closing()
                    and (self.cycle is None or self.cycle.response_complete))

        def _close(self):
            self._disarm()
            self.connections.discard(self)
            self.transport.close()

        def _arm(self):
            """Give the connection HEAD_TIMEOUT_S for its next request head."""
            self._disarm()
            self._waited = self.cycle
            self._timer = self.loop.call_later(web.head_timeout_s, self._late)

        def _disarm(self):
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None

        def _late(self):
            self._timer = None
            if self.cycle is self._waited and self._idle():  # no request head came
                web.timed_out += 1
                self._close()

        def connection_lost(self, exc):
            self._disarm()
            super().connection_lost(exc)

        def on_response_complete(self):
            self._arm()
            super().on_response_complete()

        def handle_websocket_upgrade(self, event):
            self._disarm()
            self._upgraded = True
            super().handle_websocket_upgrade(event)

    return Bounded


def _imports():
    try:
        import starlette  # noqa: F401
        import uvicorn  # noqa: F401
    except ImportError as exc:
        raise ImportError(f"the live view needs Starlette and uvicorn ({exc}); install "
                          "them with: pip install 'vplnet[live]'") from None


class WebServer:
    """Serves one :class:`~vplnet.live.LiveView` (its checks, state and images).

    Parameters
    ----------
    view : LiveView
    max_fps : float, default 60
        At most this many pushes a second to each client (above a camera's rate, so that
        a frame is pushed as soon as it is there; a faster loop is pushed its latest).
    """

    def __init__(self, view, *, max_fps=60.0):
        self.view = view
        self.min_interval = 1.0 / float(max_fps)
        self.loop = None
        self._server = None
        self._thread = None
        self._stopping = False
        self._pending = False
        self._changed = None  # an asyncio.Event, replaced after every wake
        self.clients = 0  # WebSocket clients
        self.owners = 0  # of which logged in (the cookie or the token header)
        self.max_connections = max_connections()
        self.head_timeout_s = HEAD_TIMEOUT_S
        self.evicted = 0  # connections closed for a newer one, waiting for a request
        self.busy = 0  # connections answered 503: every one busy
        self.timed_out = 0  # connections closed without a request head in time
        self.lingering = set()  # transports of refused connections, their 503 read

    # -- the caller's side -----------------------------------------------------------------
    def start(self, host, port):
        """Bind ``host:port``, start serving; returns the port (the chosen one for 0)."""
        _imports()
        import uvicorn

        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((host, port))
            sock.listen(LISTEN_QUEUE)
            sock.setblocking(False)
        except OSError as exc:
            sock.close()
            raise OSError(f"the live view cannot listen on {host}:{port} ({exc.strerror or exc})"
                          ) from None
        port = sock.getsockname()[1]
        config = uvicorn.Config(self._app(), log_config=None, log_level="critical",
                                access_log=False, lifespan="off", loop="asyncio",
                                http=_protocol(self), backlog=BACKLOG,
                                ws="websockets-sansio", ws_max_size=4096,
                                timeout_graceful_shutdown=1, server_header=False,
                                date_header=False)
        self._server = uvicorn.Server(config)
        started = threading.Event()
        self._thread = threading.Thread(target=self._serve, args=(sock, started),
                                        daemon=True, name="vplnet-view")
        self._thread.start()
        deadline = time.monotonic() + START_TIMEOUT_S
        while not self._server.started:
            if not self._thread.is_alive() or time.monotonic() > deadline:
                self._server.should_exit = True
                self._thread.join(1.0)
                sock.close()
                raise RuntimeError(f"the live view did not start on {host}:{port} "
                                   f"within {START_TIMEOUT_S:g} s")
            started.wait(0.01)
        try:  # asyncio listened again with the backlog it accepts per tick: a flood of
            # connects then overflows that queue and a page's connect waits out a SYN retry
            sock.listen(LISTEN_QUEUE)
        except OSError:
            pass
        return port

    def stop(self):
        """Stop serving: bounded (:data:`CLOSE_TIMEOUT_S`), also when the thread has died."""
        self._stopping = True
        server, thread = self._server, self._thread
        if server is None:
            return
        server.should_exit = True
        self.wake()
        if thread is not None:
            thread.join(CLOSE_TIMEOUT_S)
            if thread.is_alive() and self.loop is not None:
                server.force_exit = True
                try:
                    self.loop.call_soon_threadsafe(self.loop.stop)
                except RuntimeError:
                    pass
                thread.join(1.0)

    def wake(self):
        """Tell the pushers there is something new (from any thread; cheap: at most one
        call into the event loop is pending)."""
        loop = self.loop
        if loop is None or self._pending:
            return
        self._pending = True
        try:
            loop.call_soon_threadsafe(self._notify)
        except RuntimeError:  # the loop has closed
            pass

    # -- the server's thread --------------------------------------------------------------
    def _serve(self, sock, started):
        """The server thread's body (an exception here ends the thread; a
        :class:`~vplnet.live.LiveLoop` running then stops the robot and fails the run)."""
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        loop.set_exception_handler(self._loop_error)
        self.loop = loop
        self._changed = asyncio.Event()
        try:
            loop.run_until_complete(self._server.serve(sockets=[sock]))
        finally:
            self.loop = None
            try:
                if self.lingering:  # refused ones whose close is pending: closed now
                    for transport in list(self.lingering):
                        transport.abort()
                    loop.run_until_complete(asyncio.sleep(0))  # (their sockets close)
            except Exception:  # noqa: BLE001
                pass
            try:
                loop.close()
            except Exception:  # noqa: BLE001
                pass
            sock.close()
        if not self._stopping:
            raise RuntimeError("the live view's server stopped by itself")

    def _loop_error(self, loop, context):
        """The event loop's errors (an accept out of file descriptors, a callback that
        raised): one log line a second through the view, not a traceback each."""
        exc = context.get("exception")
        what = str(context.get("message") or "the event loop failed")
        self.view._request_failed(exc if exc is not None else RuntimeError(what),
                                  what=f"the server: {what}")

    def _notify(self):
        self._pending = False
        ev, self._changed = self._changed, asyncio.Event()
        ev.set()

    def _app(self):
        from starlette.applications import Starlette
        from starlette.responses import JSONResponse, PlainTextResponse, Response
        from starlette.routing import Route, WebSocketRoute
        from starlette.websockets import WebSocketDisconnect

        view = self

        def headers(extra=()):
            h = dict(SECURITY_HEADERS)
            h["Content-Security-Policy"] = CSP
            h.update(extra)
            return h

        def refuse(code, text, extra=(), count=True):
            if count:
                self.view.refused += 1
            return PlainTextResponse("vplnet view: " + text + "\n", status_code=code,
                                     headers=headers(extra))

        def answer(body, kind):
            return Response(body, media_type=kind, headers=headers())

        def hdrs(request):
            return {k.lower(): v for k, v in request.headers.items()}

        async def page(request):
            v = view.view
            given = request.query_params.getlist(TOKEN_QUERY) if v.token else []
            if given:  # the printed URL: the token for a cookie, then the page without it
                if len(given) != 1 or not v.token_ok(given[0]):
                    return refuse(403, "a wrong token in the URL (open the URL printed on "
                                       "the terminal of this run)")
                cookie = (f"{v.cookie_name}={v.token}; Path=/; HttpOnly; "
                          "SameSite=Strict")
                return Response(b"", status_code=303, headers=headers(
                    [("Location", "/"), ("Set-Cookie", cookie)]))
            return answer(v.page(authorised=v.authorised(hdrs(request))),
                          "text/html; charset=utf-8")

        async def script(request):
            return answer(view.view.script(), "text/javascript; charset=utf-8")

        async def css(request):
            return answer(view.view.stylesheet(), "text/css; charset=utf-8")

        async def state(request):
            return answer(json.dumps(view.view.state()), "application/json")

        async def frame(request):
            return answer(view.view.frame_png(), "image/png")

        async def window(request):
            data = view.view._image("window")[1]
            if data is None:
                return refuse(404, "no window yet", count=False)
            return answer(data, "image/png")

        async def read_only(request):
            return refuse(405, "read-only (GET and HEAD only)", [("Allow", "GET, HEAD")])

        async def post_input(request):
            v = view.view
            if v.controls is None:
                return await read_only(request)
            if not v.origin_allowed(request.headers.get("origin")):
                return refuse(403, "this Origin may not send input (only the view's own "
                                   "page)")
            if not v.authorised(hdrs(request)):
                return refuse(403, "no or a wrong token: open the URL printed on the "
                                   "terminal (its login cookie), or send the token in the "
                                   f"{TOKEN_HEADER} header")
            length = request.headers.get("content-length")
            if length is not None and (not length.isdigit() or int(length) > MAX_BODY):
                return refuse(413, f"the body is over {MAX_BODY} bytes", count=False)
            body = b""
            try:
                async with asyncio.timeout(BODY_TIMEOUT_S):
                    async for chunk in request.stream():
                        body += chunk
                        if len(body) > MAX_BODY:
                            return refuse(413, f"the body is over {MAX_BODY} bytes",
                                          count=False)
            except TimeoutError:
                return refuse(408, f"the body did not come within {BODY_TIMEOUT_S:g} s",
                              [("Connection", "close")], count=False)
            kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
            if kind != "application/json":
                return refuse(415, f"Content-Type {kind!r}: expected application/json",
                              count=False)
            try:
                msg = json.loads(body)
            except (ValueError, RecursionError):  # (a body of 1,000 nested lists)
                msg = None
            if not isinstance(msg, dict) or not isinstance(msg.get("action"), str) \
                    or not isinstance(msg.get("label"), str):
                return refuse(400, 'the body should be JSON {"action": ..., "label": ...} '
                                   "of two strings", count=False)
            action, label = msg["action"], msg["label"]
            status, text = v.handle_input(action, label)
            if status != 200:
                return refuse(status, text, count=False)
            return JSONResponse({"ok": True, "note": text}, headers=headers())

        async def ws(websocket):
            v = view.view
            if not v.origin_allowed(websocket.headers.get("origin")):
                v.refused += 1
                await websocket.close(code=1008)  # before accept: a 403 to the upgrade
                return
            # a logged-in page's socket: while one is open, what it pressed stays held
            owner = v.controls is not None and v.authorised(
                {k.lower(): x for k, x in websocket.headers.items()})
            if not owner and view.clients - view.owners >= MAX_VIEWERS:
                await websocket.close(code=1013)  # before accept: try again later
                return
            view.clients += 1  # (before the accept's await: counted when checked above)
            view.owners += owner
            try:
                await websocket.accept()
            except BaseException:
                view.clients -= 1
                view.owners -= owner
                raise
            done = asyncio.Event()

            async def receive():
                try:
                    msg = await websocket.receive()
                    if msg.get("type") == "websocket.receive":
                        await websocket.close(code=1003)  # input goes by POST
                except (WebSocketDisconnect, RuntimeError):
                    pass
                done.set()

            reader = asyncio.ensure_future(receive())
            sent = {"state": None, "frame": None, "window": None}
            last = 0.0  # when this client was last sent something (time.monotonic)
            try:
                while not done.is_set() and not view._stopping:
                    if sent["state"] == v.state_key():  # nothing new: wait for it (or a tick)
                        changed = view._changed
                        waiter = asyncio.ensure_future(changed.wait())
                        await asyncio.wait({waiter, reader}, timeout=0.5,
                                           return_when=asyncio.FIRST_COMPLETED)
                        waiter.cancel()
                        if done.is_set() or view._stopping:
                            break
                        if not changed.is_set():
                            v.touch()  # a tick: the state's ages (dead-man) move on
                    rest = last + view.min_interval - time.monotonic()
                    if rest > 0:  # at most max_fps pushes a second; then the latest
                        await asyncio.sleep(rest)
                    last = time.monotonic()
                    key = v.state_key()
                    ver = key[0]
                    await websocket.send_text(json.dumps(v.state()))
                    sent["state"] = key
                    for kind, tag in (("frame", b"F"), ("window", b"W")):
                        if sent[kind] != ver:
                            ver_i, data = v._image(kind)
                            # (version 0: nothing handed over yet; the page has the blank
                            # /frame.png already, and a push of it could arrive after the
                            # first real state)
                            if data is not None and ver_i > 0:
                                await websocket.send_bytes(tag + data)
                            sent[kind] = ver_i
            except (WebSocketDisconnect, RuntimeError, OSError):
                pass
            finally:
                reader.cancel()
                view.clients -= 1
                view.owners -= owner
                if owner and view.owners == 0:
                    v.release_all()  # the last logged-in page went away: nothing stays held

        routes = [Route(p, f, methods=["GET", "HEAD"]) for p, f in
                  (("/", page), ("/view.js", script), ("/view.css", css),
                   ("/state.json", state), ("/frame.png", frame), ("/window.png", window))]
        routes.append(Route("/input", post_input, methods=["POST"]))
        routes.append(WebSocketRoute("/ws", ws))

        async def failed(request, exc):
            # an unexpected error in a route: a 500 with the view's headers (Starlette's own
            # has none); the exception goes on to ``app`` below, which logs one line
            return refuse(500, "the request failed (the terminal of this run says why)",
                          count=False)

        inner = Starlette(routes=routes, exception_handlers={Exception: failed})

        async def app(scope, receive, send):
            """The Host check and the refusals in front of every route; a failure is one
            log line (rate-limited), not a traceback."""
            if scope["type"] not in ("http", "websocket"):
                return await inner(scope, receive, send)
            hdrs = {k.decode("latin-1").lower(): v.decode("latin-1")
                    for k, v in scope.get("headers", [])}
            v = view.view
            if not v.host_allowed(hdrs.get("host")):
                v.refused += 1
                if scope["type"] == "websocket":
                    await send({"type": "websocket.close", "code": 1008})
                    return
                return await refuse(403, "this Host is not served (use "
                                    f"{v.base_url})", count=False)(
                    scope, receive, send)
            if scope["type"] == "http":
                method, path = scope["method"], scope["path"]
                known = {"/", "/view.js", "/view.css", "/state.json", "/frame.png",
                         "/window.png", "/input"}
                if path not in known:
                    return await refuse(404, "not found", count=False)(scope, receive, send)
                if method not in ("GET", "HEAD") and not (path == "/input" and method == "POST"
                                                          and v.controls is not None):
                    allow = "GET, HEAD" if path != "/input" or v.controls is None else "POST"
                    return await refuse(405, "read-only (GET and HEAD only)" if allow ==
                                        "GET, HEAD" else "POST only", [("Allow", allow)])(
                        scope, receive, send)
                if path == "/input" and method in ("GET", "HEAD"):
                    return await refuse(405, "POST only" if v.controls else
                                        "read-only (GET and HEAD only)",
                                        [("Allow", "POST" if v.controls else "GET, HEAD")])(
                        scope, receive, send)
            try:
                await inner(scope, receive, send)
            except Exception as exc:  # noqa: BLE001 - one line, and the server goes on
                v._request_failed(exc)

        return app
