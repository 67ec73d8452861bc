"""The live view's server process: ``python -m cosim_master.live.server``.

Started by :class:`~cosim_master.live.session.LiveView`, never by hand.

This module's one job is serving the page. It polls the shared-memory ring and the
control pipe (every 20 ms), keeps the :class:`~cosim_master.live.state.LiveState` up to
date with every row, builds a frame at most ``frame_rate`` times a second, and serves:

==================  ==============================================================
``GET /``           the page (``index.html``, ``live.js``, ``live.css``; plotly.js from the
                    installed ``plotly`` package, never from the network)
``GET /events``     the frames, as server-sent events (newest first: a slow page skips)
``GET /frame``      the latest frame, once, as JSON
``POST /stop``      ask the run to stop (the only request that changes anything)
==================  ==============================================================

Every request needs the token (``?token=`` on a GET, the ``X-Live-Token`` header on the
POST, which a page of another site cannot set without a CORS preflight we never answer);
anything else is refused with 403. Responses forbid framing, sniffing, caching of the
page and referrers, and allow scripts from this server only.
"""

from __future__ import annotations

import argparse
import hmac
import json
import os
import select
import socket
import sys
import threading
import time
from collections.abc import Sequence
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib.resources import files
from typing import Any
from urllib.parse import parse_qs, urlsplit

from .broadcast import Broadcaster
from .ring import RingReader
from .state import LiveState

__all__ = ["main"]

_POLL_S = 0.02
_KEEPALIVE_S = 10.0
_HEARTBEAT_S = 2.0  # a frame at least this often while running (the clock moves on)
_FLUSH_S = 3.0  # how long the last frame may take to reach the pages
_SECURITY_HEADERS = (
    ("Content-Security-Policy", "default-src 'none'; script-src 'self'; "
     "style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; connect-src 'self'; "
     "frame-ancestors 'none'; base-uri 'none'; form-action 'none'"),
    ("X-Content-Type-Options", "nosniff"),
    ("Referrer-Policy", "no-referrer"),
    ("X-Frame-Options", "DENY"),
)
_REFUSED = b"forbidden: open the URL cosim printed when the run started (it carries the token)\n"


class _Live:
    """What the request handlers share with the main loop."""

    def __init__(self, token: str, stop_fd: int, frame_rate: float) -> None:
        self.token = token.encode()
        self.stop_fd = stop_fd
        self.frame_rate = frame_rate
        self.broadcaster = Broadcaster()
        self.state: LiveState | None = None
        self.latest = b'{"state": "waiting"}'
        page = files(__package__) / "page"
        self.assets: dict[str, tuple[str, bytes, bool]] = {
            "/": ("text/html; charset=utf-8", (page / "index.html").read_text(
                encoding="utf-8").replace("__TOKEN__", token).encode(), False),
            "/live.js": ("text/javascript; charset=utf-8", (page / "live.js").read_bytes(),
                         True),
            "/live.css": ("text/css; charset=utf-8", (page / "live.css").read_bytes(), True),
            "/plotly.min.js": ("text/javascript; charset=utf-8", _plotly_js(), True),
        }

    def authorised(self, given: str) -> bool:
        return hmac.compare_digest(given.encode(), self.token)

    def request_stop(self) -> tuple[int, str]:
        state = self.state
        if state is None:
            return 409, "the run has not started yet"
        if state.end is not None:
            return 409, "the run has ended already"
        try:
            os.write(self.stop_fd, b"s")
        except OSError as exc:
            return 503, f"the run does not listen any more: {exc}"
        state.stop_requested = True
        return 202, "stopping at the next step boundary"


def _plotly_js() -> bytes:
    from plotly.offline import get_plotlyjs

    return get_plotlyjs().encode()


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    live: _Live

    def __init__(self, sock: socket.socket, live: _Live) -> None:
        super().__init__(sock.getsockname()[:2], _Handler, bind_and_activate=False)
        self.socket.close()
        self.socket = sock  # bound and listening in the run's process
        self.live = live


class _Handler(BaseHTTPRequestHandler):
    server: _Server
    server_version = "cosim-live"
    sys_version = ""

    def log_message(self, format: str, *args: Any) -> None:
        """Quiet: the run's terminal is not the place for an access log."""

    def end_headers(self) -> None:
        for name, value in _SECURITY_HEADERS:
            self.send_header(name, value)
        super().end_headers()

    def do_GET(self) -> None:
        url = urlsplit(self.path)
        live = self.server.live
        if not live.authorised(parse_qs(url.query).get("token", [""])[0]):
            self._send(403, "text/plain; charset=utf-8", _REFUSED)
        elif url.path in live.assets:
            kind, body, cacheable = live.assets[url.path]
            self._send(200, kind, body, cache=cacheable)
        elif url.path == "/events":
            self._events(live)
        elif url.path == "/frame":
            self._send(200, "application/json", live.latest)
        else:
            self._send(404, "text/plain; charset=utf-8", b"not found\n")

    def do_POST(self) -> None:
        live = self.server.live
        length = int(self.headers.get("Content-Length") or 0)
        if 0 < length <= 4096:
            self.rfile.read(length)
        if not live.authorised(self.headers.get("X-Live-Token", "")):
            self._send(403, "text/plain; charset=utf-8", _REFUSED)
        elif urlsplit(self.path).path != "/stop":
            self._send(404, "text/plain; charset=utf-8", b"not found\n")
        else:
            code, message = live.request_stop()
            self._send(code, "application/json", json.dumps({"message": message}).encode())

    def _send(self, code: int, kind: str, body: bytes, *, cache: bool = False) -> None:
        self.send_response(code)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "private, max-age=3600" if cache else "no-store")
        self.end_headers()
        self.wfile.write(body)

    def _events(self, live: _Live) -> None:
        client = live.broadcaster.join()
        if client is None:
            self._send(503, "text/plain; charset=utf-8", b"too many pages open\n")
            return
        try:
            self.send_response(200)
            self.send_header("Content-Type", "text/event-stream")
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.connection.settimeout(_KEEPALIVE_S)  # a page that stops reading is let go
            self.wfile.write(b"retry: 2000\n\n")
            while True:
                number, payload, final = live.broadcaster.next_frame(client, _KEEPALIVE_S)
                if payload is None:
                    self.wfile.write(b": keep-alive\n\n")
                else:
                    self.wfile.write(b"data: " + payload + b"\n\n")
                self.wfile.flush()
                if payload is not None:
                    live.broadcaster.sent(client, number)
                if final:
                    return
        except OSError:  # the page went away, or stalled past the timeout
            return
        finally:
            live.broadcaster.leave(client)


class _Loop:
    """The main loop: messages and rows in, frames out."""

    def __init__(self, live: _Live, ring: RingReader, control_fd: int, pending: bytes) -> None:
        self.live = live
        self.ring = ring
        self.control_fd = control_fd
        self._pending = pending
        self._last_frame = 0.0
        self._last_version = -1

    def run(self) -> None:
        eof = False
        while not eof:
            ready, _, _ = select.select([self.control_fd], [], [], _POLL_S)
            if ready:
                chunk = os.read(self.control_fd, 65536)
                eof = not chunk
                self._pending += chunk
            *lines, self._pending = self._pending.split(b"\n")
            for line in lines:
                self._handle(json.loads(line))
            self._ingest()
            self._maybe_publish()
        state = self.live.state
        if state is not None and state.closed is None:
            state.close({"results": None, "note": "the run's process ended"})
        self._publish(final=True)

    def _handle(self, message: dict[str, Any]) -> None:
        kind = message.get("type")
        if kind == "start":
            self.ring.configure(len(message["info"]["names"]))
            self.live.state = LiveState(message)
        elif kind == "finished" and self.live.state is not None:
            self._ingest()  # the last rows came before the message
            self.live.state.finish(message)
        elif kind == "closed" and self.live.state is not None:
            self.live.state.close(message)

    def _ingest(self) -> None:
        state = self.live.state
        if state is not None:
            rows = self.ring.read()
            state.ingest(rows, self.ring.probes, self.ring.dropped + self.ring.thinned)

    def _maybe_publish(self) -> None:
        state = self.live.state
        now = time.monotonic()
        if now - self._last_frame < 1.0 / self.live.frame_rate:
            return
        changed = state is not None and state.version != self._last_version
        if changed or (state is not None and state.end is None and
                       now - self._last_frame >= _HEARTBEAT_S):
            self._publish()

    def _publish(self, *, final: bool = False) -> None:
        state = self.live.state
        self._last_frame = time.monotonic()
        if state is None:
            frame: dict[str, Any] = {"state": "closed" if final else "waiting"}
        else:
            self._last_version = state.version
            frame = state.frame()
        self.live.latest = payload = json.dumps(frame, allow_nan=False).encode()
        self.live.broadcaster.publish(payload, final=final)


def _read_hello(fd: int, timeout: float = 60.0) -> tuple[dict[str, Any], bytes]:
    """The first control message (token, frame rate), and whatever came after it."""
    data = b""
    deadline = time.monotonic() + timeout
    while b"\n" not in data:
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            raise SystemExit("cosim live view: no start message from the run")
        chunk = os.read(fd, 4096)
        if not chunk:
            raise SystemExit(0)  # the run ended before saying anything
        data += chunk
    line, _, rest = data.partition(b"\n")
    return json.loads(line), rest


def main(argv: Sequence[str] | None = None) -> int:
    """Serve the live view until the run's control pipe closes."""
    parser = argparse.ArgumentParser(prog="python -m cosim_master.live.server")
    for name in ("--listen-fd", "--ring-fd", "--control-fd", "--stop-fd"):
        parser.add_argument(name, type=int, required=True)
    args = parser.parse_args(argv)
    try:
        os.nice(5)  # the run, and in HIL the virtual DAQ, come first
    except OSError:
        pass
    hello, pending = _read_hello(args.control_fd)
    os.set_blocking(args.stop_fd, False)
    live = _Live(hello["token"], args.stop_fd, float(hello["frame_rate"]))
    server = _Server(socket.socket(fileno=args.listen_fd), live)
    serving = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.1},
                               name="cosim-live-http", daemon=True)
    serving.start()
    ring = RingReader(args.ring_fd)
    try:
        _Loop(live, ring, args.control_fd, pending).run()
        live.broadcaster.wait_delivered(_FLUSH_S)
    finally:
        server.shutdown()
        server.server_close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
