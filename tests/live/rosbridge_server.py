"""A real WebSocket server on 127.0.0.1 that speaks enough of the rosbridge v2 protocol.

It accepts ``advertise``, ``unadvertise``, ``publish``, ``subscribe`` and ``unsubscribe``
operations (JSON text frames, as rosbridge_server does), records every message it receives
with the connection it came on, and can publish to subscribers (:meth:`publish`) and drop
all connections (:meth:`drop`), refusing new ones for a while, to test reconnection.
"""

from __future__ import annotations

import asyncio
import json
import socket
import threading
import time


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class RosbridgeServer:
    def __init__(self, port=None):
        self.port = port or free_port()
        self.url = f"ws://127.0.0.1:{self.port}"
        self.received = []  # (connection number, message dict)
        self.connections = 0
        self.subscriptions = {}  # topic -> set of websockets
        self.advertised = {}  # topic -> type
        self._lock = threading.Lock()
        self._loop = None
        self._server = None
        self._clients = set()
        self._thread = None

    # -- lifecycle ------------------------------------------------------------------
    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()

    def start(self):
        started = threading.Event()

        def run():
            self._loop = asyncio.new_event_loop()
            asyncio.set_event_loop(self._loop)
            self._loop.run_until_complete(self._serve())
            started.set()
            self._loop.run_forever()

        self._thread = threading.Thread(target=run, daemon=True)
        self._thread.start()
        assert started.wait(5), "the test rosbridge server did not start"

    async def _serve(self):
        from websockets.asyncio.server import serve

        self._server = await serve(self._handler, "127.0.0.1", self.port)

    def _call(self, coro, timeout=5):
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout)

    def stop(self):
        if self._loop is None:
            return

        async def shut():
            if self._server is not None:
                self._server.close()
                await self._server.wait_closed()

        try:
            self._call(shut())
        finally:
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(5)
            self._loop = None

    def drop(self, refuse_s=0.0):
        """Close every connection; with ``refuse_s``, also stop listening for that long."""

        async def go():
            for ws in list(self._clients):
                await ws.close()
            if refuse_s > 0:
                self._server.close()
                await self._server.wait_closed()
                await asyncio.sleep(refuse_s)
                await self._serve()

        self._call(go(), timeout=refuse_s + 5)

    # -- protocol -------------------------------------------------------------------
    async def _handler(self, ws):
        with self._lock:
            self.connections += 1
            conn = self.connections
        self._clients.add(ws)
        try:
            async for text in ws:
                msg = json.loads(text)
                with self._lock:
                    self.received.append((conn, msg))
                op = msg.get("op")
                if op == "subscribe":
                    self.subscriptions.setdefault(msg["topic"], set()).add(ws)
                elif op == "unsubscribe":
                    self.subscriptions.get(msg["topic"], set()).discard(ws)
                elif op == "advertise":
                    self.advertised[msg["topic"]] = msg["type"]
                elif op == "publish":
                    for sub in list(self.subscriptions.get(msg["topic"], ())):
                        if sub is not ws:
                            await sub.send(json.dumps({"op": "publish", "topic": msg["topic"],
                                                       "msg": msg["msg"]}))
        except Exception:
            pass
        finally:
            self._clients.discard(ws)
            for subs in self.subscriptions.values():
                subs.discard(ws)

    def publish(self, topic, msg):
        """Send ``msg`` on ``topic`` to every subscriber, as rosbridge does (one whose
        connection is closing is skipped)."""

        from websockets.exceptions import ConnectionClosed

        async def go():
            for ws in list(self.subscriptions.get(topic, ())):
                try:
                    await ws.send(json.dumps({"op": "publish", "topic": topic, "msg": msg}))
                except ConnectionClosed:  # a subscriber closing now, as rosbridge drops it
                    pass

        self._call(go())

    def send_raw(self, text):
        """Send ``text`` (a str: one WebSocket text message) to every connected client, as
        a hostile or buggy peer would: any op, any topic, any size.  Waits (up to 5 s) for
        a client first: a client's handshake can be done before the server's handler has
        registered it, and a message sent then would reach no one."""
        self.wait_for(lambda: bool(self._clients), timeout=5.0)

        async def go():
            for ws in list(self._clients):
                await ws.send(text)

        self._call(go(), timeout=30)

    def messages(self, op=None, topic=None):
        with self._lock:
            return [(c, m) for c, m in self.received
                    if (op is None or m.get("op") == op)
                    and (topic is None or m.get("topic") == topic)]

    def wait_for(self, predicate, timeout=5.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            time.sleep(0.01)
        return predicate()
