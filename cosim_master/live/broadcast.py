"""Frames to every connected page, newest first: a slow page skips frames, nobody waits.

This module's one job is the hand-over between the frame builder and the page
connections. :meth:`Broadcaster.publish` replaces the current frame and returns at once;
each connection's thread sends whatever frame is newest when it is ready for one, so a
slow or stalled page drops the frames in between and holds back no one else.
"""

from __future__ import annotations

import threading
import time

__all__ = ["Broadcaster"]


class Broadcaster:
    """The latest frame, a sequence number, and the connections that follow it.

    Parameters
    ----------
    max_clients : int
        Connections served at once; more are refused (:meth:`join` returns False).
    """

    def __init__(self, max_clients: int = 8) -> None:
        self.max_clients = max_clients
        self._cond = threading.Condition()
        self._seq = 0
        self._payload: bytes | None = None
        self._final = False
        self._sent: dict[int, int] = {}  # connection id -> last sequence number sent
        self._next_id = 0

    @property
    def clients(self) -> int:
        """Connections following the frames now."""
        with self._cond:
            return len(self._sent)

    def publish(self, payload: bytes, *, final: bool = False) -> int:
        """Make ``payload`` the current frame; ``final``: the last one. Returns its number."""
        with self._cond:
            self._seq += 1
            self._payload = payload
            self._final = final
            self._cond.notify_all()
            return self._seq

    def join(self) -> int | None:
        """A new connection's id, or None when :attr:`max_clients` are connected."""
        with self._cond:
            if len(self._sent) >= self.max_clients:
                return None
            self._next_id += 1
            self._sent[self._next_id] = 0
            return self._next_id

    def leave(self, client: int) -> None:
        """The connection ``client`` closed."""
        with self._cond:
            self._sent.pop(client, None)
            self._cond.notify_all()

    def next_frame(self, client: int, timeout: float) -> tuple[int, bytes | None, bool]:
        """The newest frame ``client`` has not sent, waiting up to ``timeout`` s.

        Returns ``(number, payload, final)``; payload None if nothing new came in time.
        Call :meth:`sent` once the payload is out.
        """
        with self._cond:
            seen = self._sent.get(client, 0)
            if not self._cond.wait_for(lambda: self._seq > seen, timeout):
                return seen, None, False
            return self._seq, self._payload, self._final

    def sent(self, client: int, number: int) -> None:
        """``client`` has written frame ``number`` to its page."""
        with self._cond:
            if client in self._sent:
                self._sent[client] = number
                self._cond.notify_all()

    def wait_delivered(self, timeout: float) -> bool:
        """Wait until every connection has sent the current frame (or left); True if so."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while any(seq < self._seq for seq in self._sent.values()):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return True
