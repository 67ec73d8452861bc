"""The row ring in shared memory: how recorded rows go from the run to the live view's process.

This module's one job is the layout and the two ends of a single-producer ring that never
blocks its producer. The run (:class:`RingWriter`, called once per recorded block) copies
the block into the ring and then publishes the new row count; the live view's process
(:class:`RingReader`, polling) copies out what is new. When the reader falls more than a
ring behind, the oldest rows are overwritten: the reader notices, skips them and counts
them as dropped. The run's own results never depend on the ring.

Layout (one file mapping, unlinked in ``/dev/shm`` as soon as it is made; the live
view's process inherits the descriptor)::

    header[WRITTEN]   rows published so far (monotonic; row r sits at r % capacity)
    header[WIDTH]     float64 columns per row (the run's recorded names)
    header[CAPACITY]  rows the ring holds
    header[THINNED]   rows the writer left out to keep within its budget (a fast run)
    probes[N_PROBES]  float64 values sampled with each block (wall clock, HIL counters)
    rows[CAPACITY, WIDTH]

Ordering: the rows are written before the count that publishes them and read after
seeing it, and the count is read again after the copy to detect overwritten rows. That
relies on the total store order of x86-64 (as :mod:`cosim_master.hil.virtual.shared_memory` does).
"""

from __future__ import annotations

import mmap
import os
import tempfile
import time

import numpy as np

__all__ = ["N_PROBES", "RING_BYTES", "RingReader", "RingWriter", "create_ring_file"]

WRITTEN, WIDTH, CAPACITY, THINNED = 0, 1, 2, 3
_HEADER = 8  # int64 slots
N_PROBES = 16  # float64 slots
RING_BYTES = 16 * 1024 * 1024  # about 200 000 rows of the usual 10 columns
# Rows per second of wall time the writer hands on: 25 times a 10 kHz HIL run. The compiled
# kernel records a few million rows a second, more than a view can bin or a viewer see;
# beyond the budget whole blocks are left out (and counted), which keeps the view's cost
# to the run and its process's CPU bounded whatever the run's speed.
BUDGET_ROWS_PER_S = 250_000
_ROWS_OFFSET = 8 * (_HEADER + N_PROBES)


def create_ring_file(size: int = RING_BYTES) -> int:
    """A zeroed, already unlinked shared-memory file of ``size`` bytes; returns its descriptor."""
    folder = "/dev/shm" if os.path.isdir("/dev/shm") else tempfile.gettempdir()
    fd, name = tempfile.mkstemp(prefix="cosim_live_", suffix=".shm", dir=folder)
    try:
        os.unlink(name)  # no name left behind, however either process ends
        os.ftruncate(fd, size)
    except BaseException:
        os.close(fd)
        raise
    return fd


class _Ring:
    def __init__(self, fd: int) -> None:
        size = os.fstat(fd).st_size
        self._map = mmap.mmap(fd, size)
        self.header = np.frombuffer(self._map, dtype=np.int64, count=_HEADER, offset=0)
        self.probes = np.frombuffer(self._map, dtype=np.float64, count=N_PROBES,
                                    offset=8 * _HEADER)
        self._size = size
        self.rows = np.empty((0, 1))
        self.capacity = 0

    def _view(self, width: int) -> None:
        capacity = (self._size - _ROWS_OFFSET) // (8 * width)
        if capacity < 1:
            raise ValueError(f"a ring of {self._size} bytes holds no row of {width} columns")
        self.capacity = capacity
        self.rows = np.frombuffer(self._map, dtype=np.float64, count=capacity * width,
                                  offset=_ROWS_OFFSET).reshape(capacity, width)

    def close(self) -> None:
        """Drop the views and unmap (idempotent)."""
        if self._map.closed:
            return
        del self.header, self.probes, self.rows
        try:
            self._map.close()
        except BufferError:  # a view still exported somewhere: leave it to the GC
            pass


class RingWriter(_Ring):
    """The run's end: :meth:`write` one block, never waiting for anyone.

    Parameters
    ----------
    fd : int
        Descriptor of a file from :func:`create_ring_file` (kept open by the caller).
    budget : float
        Rows per second of wall time handed on (a token bucket, one second's burst); a
        block beyond it is left out and counted in ``header[THINNED]``.
    """

    def __init__(self, fd: int, budget: float = BUDGET_ROWS_PER_S) -> None:
        super().__init__(fd)
        self.budget = float(budget)
        self._allowance = self.budget
        self._last = time.monotonic()
        self._thinned = 0

    def configure(self, width: int) -> int:
        """Lay the ring out for rows of ``width`` columns; returns the capacity in rows."""
        self._view(width)
        # Touch every page now, before the first step: a first write to a shared page
        # faults (tens of microseconds per block if left to the loop).
        self.rows.fill(0.0)
        self.header[WIDTH] = width
        self.header[CAPACITY] = self.capacity
        self.header[WRITTEN] = 0
        self.header[THINNED] = 0
        self._written = 0
        self._thinned = 0
        self._allowance = self.budget
        self._last = time.monotonic()
        return self.capacity

    def write(self, block: np.ndarray) -> None:
        """Copy ``block`` (rows x width) into the ring, then publish it.

        The whole per-block cost of the live view in the run: one or two ``memcpy``, or
        nothing when the run is faster than the budget (the block is counted as thinned).
        """
        rows, capacity = self.rows, self.capacity
        n = len(block)
        now = time.monotonic()
        self._allowance = min(self.budget, self._allowance + (now - self._last) * self.budget)
        self._last = now
        if n > self._allowance:
            self._thinned += n
            self.header[THINNED] = self._thinned
            return
        self._allowance -= n
        written = self._written
        if n > capacity:  # only the newest rows fit
            written += n - capacity
            block = block[n - capacity:]
            n = capacity
        pos = written % capacity
        first = min(n, capacity - pos)
        rows[pos:pos + first] = block[:first]
        if first < n:
            rows[:n - first] = block[first:]
        self._written = written + n
        self.header[WRITTEN] = self._written


class RingReader(_Ring):
    """The live view's end: :meth:`read` what was published since the last call.

    Attributes
    ----------
    dropped : int
        Rows the reader lost because the writer overwrote them first.
    thinned : int
        Rows the writer left out to keep within its budget.
    """

    def __init__(self, fd: int) -> None:
        super().__init__(fd)
        self._read = 0
        self.dropped = 0

    def configure(self, width: int) -> None:
        """Lay the ring out as the writer did (``width`` from the run's start message)."""
        self._view(width)
        self._read = 0
        self.dropped = 0

    def read(self) -> np.ndarray:
        """A copy of the rows published since the last call, oldest first (maybe empty)."""
        capacity = self.capacity
        if capacity == 0:
            return np.empty((0, 0))
        written = int(self.header[WRITTEN])
        start = max(self._read, written - capacity)
        self.dropped += start - self._read
        n = written - start
        if n <= 0:
            return np.empty((0, self.rows.shape[1]))
        pos = start % capacity
        first = min(n, capacity - pos)
        out = np.empty((n, self.rows.shape[1]))
        out[:first] = self.rows[pos:pos + first]
        if first < n:
            out[first:] = self.rows[:n - first]
        # Rows the writer reached again while we copied are not what they were.
        overwritten = int(self.header[WRITTEN]) - capacity - start
        self._read = written
        if overwritten > 0:
            self.dropped += min(overwritten, n)
            out = out[overwritten:]
        return out

    @property
    def thinned(self) -> int:
        """Rows the writer left out to keep within its budget (a run faster than the view)."""
        return int(self.header[THINNED]) if self.capacity else 0
