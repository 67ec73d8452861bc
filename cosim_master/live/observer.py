"""The live view's observer: the only part of the live view that runs inside the run.

This module's one job is to hand the run's data to the live view's process without ever
making the run wait. Per recorded block it samples a few counters and copies the block
into the shared-memory ring (:class:`~cosim_master.live.ring.RingWriter`): tens of
microseconds for a block of 4096 rows, nothing else. No thread, no socket, no lock, no
formatting: gridding, thinning and serving happen in the other process, whose pace the
run never sees. At the start and the end it sends one short message over a non-blocking
pipe (the run's description; how it ended).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from typing import Any, TextIO

import numpy as np

from cosim_master.jsonable import jsonable
from cosim_master.observers.base import Observer, RunInfo, RunStatus

from .probes import Probe
from .ring import RingWriter
from .state import run_info_to_json

__all__ = ["ControlChannel", "LiveObserver"]


class ControlChannel:
    """Messages to the live view's process: one JSON object per line, never blocking.

    A message that does not fit the pipe, or a pipe whose reader is gone, is dropped with
    one warning: the live view may lose its messages, the run never waits for it.
    """

    def __init__(self, fd: int, stream: TextIO | None = None) -> None:
        os.set_blocking(fd, False)
        self.fd: int | None = fd
        self._stream = stream
        self.lost = False

    def send(self, message: dict[str, Any]) -> None:
        """Write ``message`` (small: the pipe holds 64 KiB)."""
        if self.fd is None:
            return
        data = (json.dumps(jsonable(message), allow_nan=False) + "\n").encode()
        try:
            written = os.write(self.fd, data)
        except (BlockingIOError, BrokenPipeError, OSError) as exc:
            self._lose(f"{type(exc).__name__}: {exc}")
            return
        if written != len(data):
            self._lose("the pipe to the live view is full")

    def _lose(self, why: str) -> None:
        if not self.lost:
            self.lost = True
            print(f"cosim: the live view stopped taking messages ({why}); the run goes on",
                  file=self._stream or sys.stderr)

    def close(self) -> None:
        """Close the pipe (idempotent): the live view's process then ends."""
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


class LiveObserver(Observer):
    """Copy every recorded block into the ring; tell the live view how the run starts and ends.

    Parameters
    ----------
    ring : RingWriter
        The shared-memory ring of the live view's process.
    channel : ControlChannel
        Its control pipe.
    probe : Probe
        What to sample with each block (see :mod:`cosim_master.live.probes`).
    """

    def __init__(self, ring: RingWriter, channel: ControlChannel, probe: Probe) -> None:
        self._ring = ring
        self._channel = channel
        self._probe = probe
        self._fill = probe.fill
        self._probes = ring.probes
        self._write = ring.write
        self.rows = 0

    def simulation_initialized(self, info: RunInfo) -> None:
        """Lay the ring out for the run's columns and send the run's description."""
        capacity = self._ring.configure(len(info.names))
        self._fill(self._probes)
        self._channel.send({"type": "start", "info": run_info_to_json(info),
                            "capacity": capacity, "probes": list(self._probe.names),
                            "hil": self._probe.describe(), "wall0": time.monotonic()})

    def block_complete(self, block: np.ndarray) -> None:
        """Sample the counters and copy the rows into the ring: the whole per-block cost."""
        self._fill(self._probes)
        self._write(block)

    def finished(self, status: RunStatus) -> None:
        """Say how the run ended (and, in HIL, the DAQ's safe state)."""
        self._fill(self._probes)
        self._channel.send({"type": "finished", "ok": status.ok, "reason": status.reason,
                            "steps": status.steps, "t_end": _finite(status.t_end),
                            "tau_end": _finite(status.tau_end),
                            "wall_time_s": _finite(status.wall_time_s),
                            "hil": self._probe.final()})


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None
