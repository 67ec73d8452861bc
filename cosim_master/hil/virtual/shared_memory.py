"""The shared-memory block between the master and the virtual-DAQ process.

This module's one job is the layout and the handshake of the per-step exchange, used by
both sides. Why shared memory: a step at 10 kHz leaves 100 us for everything. Measured on
the 2-core development VM (``python -m cosim_master.hil.bench``, quiet machine, 50 us of
master work between round trips), a round trip master -> DAQ process -> master costs
1.0 us (p50; 2.5 us p99) in shared memory with both sides spinning on sequence numbers,
45 us (p50; 99 us p99) when the DAQ side sleeps in a futex and is woken (waking an idle
vCPU), and 87 us (p50; 172 us p99) over a ``multiprocessing`` pipe. Spinning is the
fastest but takes a whole core per spinning process; on a machine with other work the
scheduler then preempts the spinner for milliseconds. So the virtual DAQ spins for a
bounded time (``SimOptions.spin``, two periods by default) and then sleeps in a futex on
the command sequence word, which the master wakes only when the DAQ says it sleeps
(``header[WAITING]``). That flag can be read stale (x86 reorders a store before a later
load), so the futex wait has a short timeout: a lost wake-up costs at most that, never a
hang.

Layout (one page-aligned file mapping in ``/dev/shm``; the virtual DAQ unlinks it right
after creating it and hands the child an inherited descriptor, so that no name is left
behind whenever either side dies): an int64 header, then float64 values::

    header[CMD]        k + 1 when the command of step k has been written (master)
    header[SAMPLE]     k + 1 when the sample of step k has been written (child)
    header[MISSES]     commands that reached the DAQ after their deadline (child)
    header[RUN]        consecutive misses up to the latest step (child)
    header[REQUEST]    1: a control message waits on the pipe (master)
    header[WAITING]    1: the DAQ sleeps in the futex (child)
    header[WATCHDOG]   1: no command came within the watchdog time: outputs safe (child)
    header[PING]       n: a round trip of the paced warm-up, no step (master)
    header[PONG]       n: answered (child)
    word[0]            int32 futex word: the low 31 bits of header[CMD] (master)
    values[ORIGIN]     wall-clock origin of the sample clock, perf_counter s (master)
    values[PERIOD]     wall-clock period (master)
    values[DEADLINE]   how long after its sample instant a command may arrive (master)
    command[n_out]     the command of the latest step, signal units (master)
    sample[n_in]       the latest sample, signal units (child)

Ordering: data is written before the sequence number that publishes it, and read after
seeing it. The compiled kernel's side (``kernel/c/ck_vdaq.c``) uses release stores and
acquire loads, correct on any CPU; the Python side relies on the total store order of
x86-64 (and the interpreter's own memory traffic in between), which a weakly ordered CPU
(aarch64) does not guarantee.
"""

from __future__ import annotations

import ctypes
import mmap
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["CMD", "MISSES", "PING", "PONG", "REQUEST", "RUN", "SAMPLE", "WAITING", "WATCHDOG",
           "Exchange", "Futex"]

CMD, SAMPLE, MISSES, RUN, REQUEST, WAITING, WATCHDOG, PING, PONG = range(9)
_HEADER = 16  # int64 slots
_WORDS = 2  # int32 futex words (one int64 slot)
ORIGIN, PERIOD, DEADLINE = 0, 1, 2
_VALUES = 4  # float64 slots before the command
_SYS_FUTEX = {"x86_64": 202, "aarch64": 98}
_FUTEX_WAIT, _FUTEX_WAKE = 0, 1


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class Futex:
    """Wait on and wake a 32-bit word in shared memory (Linux ``futex(2)``).

    Where there is no futex (another OS or CPU), :meth:`wait` sleeps for the timeout
    and :meth:`wake` does nothing: slower, still correct, since waiters re-check.
    """

    def __init__(self, address: int) -> None:
        self.address = address
        number = _SYS_FUTEX.get(platform.machine()) if sys.platform == "linux" else None
        self._syscall: Any = None
        if number is not None:
            libc = ctypes.CDLL(None, use_errno=True)
            fn = libc.syscall
            fn.restype = ctypes.c_long
            fn.argtypes = [ctypes.c_long, ctypes.c_void_p, ctypes.c_int, ctypes.c_int,
                           ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
            self._syscall = fn
            self._number = number
        self._timeout = _Timespec(0, 0)

    def wait(self, expected: int, timeout: float) -> None:
        """Sleep while the word equals ``expected``, at most ``timeout`` s (may wake early)."""
        if self._syscall is None:
            time.sleep(timeout)
            return
        self._timeout.tv_sec = int(timeout)
        self._timeout.tv_nsec = int((timeout % 1.0) * 1e9)
        self._syscall(self._number, self.address, _FUTEX_WAIT, expected,
                      ctypes.addressof(self._timeout), None, 0)

    def wake(self) -> None:
        """Wake the waiter, if any."""
        if self._syscall is not None:
            self._syscall(self._number, self.address, _FUTEX_WAKE, 1, None, None, 0)


class Exchange:
    """A mapping of the shared block with numpy views on its parts.

    Use :meth:`create` in the master and :meth:`attach` in the child.

    Attributes
    ----------
    header : numpy.ndarray
        int64 sequence numbers and counters (indices ``CMD``, ``SAMPLE``, ...).
    word : numpy.ndarray
        int32 futex word(s).
    futex : Futex
        On ``word[0]``.
    values : numpy.ndarray
        float64 clock settings (``ORIGIN``, ``PERIOD``, ``DEADLINE``).
    command, sample : numpy.ndarray
        float64 command (``n_out``) and sample (``n_in``) buffers.
    path : Path
        The backing file (gone after :meth:`unlink`).
    """

    def __init__(self, path: Path, n_in: int, n_out: int, *, create: bool,
                 fd: int | None = None) -> None:
        self.path = Path(path)
        self.n_in, self.n_out = n_in, n_out
        # An open descriptor to hand to a child (``pass_fds``); see create_unlinked.
        self.fd: int | None = None
        self._linked = create  # the name is ours to remove
        size = 8 * (_HEADER + _WORDS // 2 + _VALUES + n_out + n_in)
        size = max(mmap.PAGESIZE, -(-size // mmap.PAGESIZE) * mmap.PAGESIZE)
        own = fd is None
        if fd is None:
            flags = os.O_RDWR | (os.O_CREAT | os.O_EXCL if create else 0)
            fd = os.open(self.path, flags, 0o600)
        try:
            if create:
                os.ftruncate(fd, size)
            self._map = mmap.mmap(fd, size)
        finally:
            if own:
                os.close(fd)
        self.header = np.frombuffer(self._map, dtype=np.int64, count=_HEADER, offset=0)
        self.word = np.frombuffer(self._map, dtype=np.int32, count=_WORDS, offset=8 * _HEADER)
        base = _HEADER + _WORDS // 2
        self.values = np.frombuffer(self._map, dtype=np.float64, count=_VALUES,
                                    offset=8 * base)
        self.command = np.frombuffer(self._map, dtype=np.float64, count=n_out,
                                     offset=8 * (base + _VALUES))
        self.sample = np.frombuffer(self._map, dtype=np.float64, count=n_in,
                                    offset=8 * (base + _VALUES + n_out))
        self.futex = Futex(ctypes.addressof(ctypes.c_int32.from_buffer(self._map,
                                                                       8 * _HEADER)))

    @classmethod
    def create(cls, n_in: int, n_out: int) -> Exchange:
        """A new zeroed block in ``/dev/shm`` (the temporary folder if there is none)."""
        folder = "/dev/shm" if os.path.isdir("/dev/shm") else tempfile.gettempdir()
        fd, name = tempfile.mkstemp(prefix="cosim_hil_", suffix=".shm", dir=folder)
        os.close(fd)
        os.unlink(name)  # mkstemp only reserved a unique name; O_EXCL creates it again
        return cls(Path(name), n_in, n_out, create=True)

    @classmethod
    def create_unlinked(cls, n_in: int, n_out: int) -> Exchange:
        """A new zeroed block whose file is unlinked at once; :attr:`fd` stays open.

        Pass :attr:`fd` to the child (``pass_fds``, then :meth:`attach_fd`) and close it
        with :meth:`close_fd` once the child runs: with no name in ``/dev/shm`` at any
        time after this returns, a master killed at any moment leaks nothing.
        """
        folder = "/dev/shm" if os.path.isdir("/dev/shm") else tempfile.gettempdir()
        fd, name = tempfile.mkstemp(prefix="cosim_hil_", suffix=".shm", dir=folder)
        try:
            os.unlink(name)
            ex = cls(Path(name), n_in, n_out, create=True, fd=fd)
            ex._linked = False  # gone already: a later unlink must not hit a namesake
        except BaseException:
            os.close(fd)
            raise
        ex.fd = fd
        return ex

    @classmethod
    def attach(cls, path: str | Path, n_in: int, n_out: int) -> Exchange:
        """Map the block the master created."""
        return cls(Path(path), n_in, n_out, create=False)

    @classmethod
    def attach_fd(cls, fd: int, n_in: int, n_out: int) -> Exchange:
        """Map the block of an inherited descriptor (closed here: the mapping stays)."""
        try:
            return cls(Path(f"/proc/self/fd/{fd}"), n_in, n_out, create=False, fd=fd)
        finally:
            os.close(fd)

    def close_fd(self) -> None:
        """Close :attr:`fd` (idempotent); the mappings stay valid."""
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def unlink(self) -> None:
        """Remove the backing file; the mappings stay valid (idempotent)."""
        if not self._linked:
            return
        self._linked = False
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass

    def close(self) -> None:
        """Drop the numpy views and unmap (idempotent)."""
        self.close_fd()
        if self._map.closed:
            return
        del self.header, self.word, self.values, self.command, self.sample, self.futex
        try:
            self._map.close()
        except BufferError:  # a view still exported somewhere: leave it to the GC
            pass
